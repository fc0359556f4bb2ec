//! Octahedral maps between unit directions and the unit square, and the grid of
//! baked view directions built on them (docs/design.md §3, "Views").
//!
//! Convention: `+z` is up and a view direction `ω` points from the scene
//! towards the camera. `u` grows with `x`, `v` with `y`.
//!
//! * **Full sphere** (`octa_encode`/`octa_decode`): the classic octahedral map.
//!   The upper hemisphere fills the inner diamond of the square, the lower one
//!   is folded out into the four corners, which all meet at `−z`.
//! * **Upper hemisphere** (`hemi_octa_encode`/`hemi_octa_decode`): the upper
//!   half of the octahedron alone, rotated by 45° so that its diamond fills the
//!   whole square. The square's border is the horizon `z = 0`.

use crate::Vec3;

/// Sign that treats `+0.0` and `-0.0` alike as positive, so folds are stable.
#[inline]
fn sign_nz(v: f64) -> f64 {
    if v < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// Unit direction → `[0,1]²` over the full sphere. `d` need not be unit but
/// must be non-zero.
pub fn octa_encode(d: Vec3) -> [f64; 2] {
    let l1 = d.x.abs() + d.y.abs() + d.z.abs();
    let (mut px, mut py) = (d.x / l1, d.y / l1);
    if d.z < 0.0 {
        (px, py) = (
            (1.0 - py.abs()) * sign_nz(px),
            (1.0 - px.abs()) * sign_nz(py),
        );
    }
    [(px + 1.0) * 0.5, (py + 1.0) * 0.5]
}

/// `[0,1]²` → unit direction over the full sphere (inverse of [`octa_encode`]).
pub fn octa_decode(uv: [f64; 2]) -> Vec3 {
    let (px, py) = (uv[0] * 2.0 - 1.0, uv[1] * 2.0 - 1.0);
    let z = 1.0 - px.abs() - py.abs();
    let (x, y) = if z < 0.0 {
        (
            (1.0 - py.abs()) * sign_nz(px),
            (1.0 - px.abs()) * sign_nz(py),
        )
    } else {
        (px, py)
    };
    Vec3::new(x, y, z).normalize()
}

/// Unit direction with `z ≥ 0` → `[0,1]²`. Directions below the horizon are
/// first projected onto it (the nearest upper-hemisphere direction); straight
/// down, where every horizon direction is equally near, maps to `+x`.
pub fn hemi_octa_encode(d: Vec3) -> [f64; 2] {
    let z = d.z.max(0.0);
    let l1 = d.x.abs() + d.y.abs() + z;
    let (px, py) = if l1 > 0.0 {
        (d.x / l1, d.y / l1)
    } else {
        (1.0, 0.0)
    };
    // Rotate the diamond |px|+|py| ≤ 1 onto the square [-1,1]².
    [(px + py + 1.0) * 0.5, (px - py + 1.0) * 0.5]
}

/// `[0,1]²` → unit direction with `z ≥ 0` (inverse of [`hemi_octa_encode`]).
pub fn hemi_octa_decode(uv: [f64; 2]) -> Vec3 {
    let (a, b) = (uv[0] * 2.0 - 1.0, uv[1] * 2.0 - 1.0);
    let (px, py) = ((a + b) * 0.5, (a - b) * 0.5);
    let z = (1.0 - px.abs() - py.abs()).max(0.0);
    Vec3::new(px, py, z).normalize()
}

/// The `V×V` grid of baked view directions: bin `(i, j)` (`i` along `u`, `j`
/// along `v`) is the square cell `[i/V, (i+1)/V) × [j/V, (j+1)/V)` of the
/// octahedral map, and its view direction is the direction of the cell centre.
/// Files store views with `j` outermost: view index `k = j·V + i`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ViewGrid {
    /// Cells per side (`V`), at least 1.
    pub v: u32,
    /// Upper hemisphere only (`z ≥ 0`) instead of the full sphere.
    pub hemisphere: bool,
}

impl ViewGrid {
    pub fn new(v: u32, hemisphere: bool) -> Self {
        assert!(v >= 1, "a view grid needs at least one cell per side");
        ViewGrid { v, hemisphere }
    }

    /// Number of views, `V²`.
    pub fn len(&self) -> usize {
        (self.v as usize) * (self.v as usize)
    }

    pub fn is_empty(&self) -> bool {
        self.v == 0
    }

    /// Map coordinates → direction for this grid's map.
    pub fn decode(&self, uv: [f64; 2]) -> Vec3 {
        if self.hemisphere {
            hemi_octa_decode(uv)
        } else {
            octa_decode(uv)
        }
    }

    /// Direction → map coordinates for this grid's map.
    pub fn encode(&self, d: Vec3) -> [f64; 2] {
        if self.hemisphere {
            hemi_octa_encode(d)
        } else {
            octa_encode(d)
        }
    }

    /// The view direction `ω` of cell `(i, j)`: the direction of its centre.
    pub fn direction(&self, i: u32, j: u32) -> Vec3 {
        let s = 1.0 / self.v as f64;
        self.decode([(i as f64 + 0.5) * s, (j as f64 + 0.5) * s])
    }

    /// All view directions in file order (`k = j·V + i`).
    pub fn directions(&self) -> Vec<Vec3> {
        (0..self.v)
            .flat_map(|j| (0..self.v).map(move |i| (i, j)))
            .map(|(i, j)| self.direction(i, j))
            .collect()
    }

    /// The cell containing direction `d`.
    pub fn nearest(&self, d: Vec3) -> (u32, u32) {
        let uv = self.encode(d);
        let cell = |t: f64| ((t * self.v as f64).floor().max(0.0) as u32).min(self.v - 1);
        (cell(uv[0]), cell(uv[1]))
    }

    /// The four cells around `d` whose centres bound it, with bilinear weights
    /// (summing to 1) in map coordinates. Across the full-sphere map's border
    /// a neighbour is the cell mirrored along that edge (the octahedral fold),
    /// so blending is continuous over the whole sphere; the hemisphere map's
    /// border is the horizon and clamps to the edge cells instead.
    pub fn bilinear(&self, d: Vec3) -> [((u32, u32), f64); 4] {
        let n = self.v as f64;
        let uv = self.encode(d);
        let (fx, fy) = (uv[0] * n - 0.5, uv[1] * n - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let corner = |dx: i64, dy: i64, w: f64| (self.wrap(x0 + dx, y0 + dy), w);
        [
            corner(0, 0, (1.0 - tx) * (1.0 - ty)),
            corner(1, 0, tx * (1.0 - ty)),
            corner(0, 1, (1.0 - tx) * ty),
            corner(1, 1, tx * ty),
        ]
    }

    /// A cell index that may lie one step outside the grid, brought back in.
    fn wrap(&self, mut i: i64, mut j: i64) -> (u32, u32) {
        let last = self.v as i64 - 1;
        if self.hemisphere {
            return (i.clamp(0, last) as u32, j.clamp(0, last) as u32);
        }
        // Folding across a vertical edge mirrors j, across a horizontal edge
        // mirrors i; a corner neighbour needs both folds.
        for _ in 0..2 {
            if i < 0 || i > last {
                i = i.clamp(0, last);
                j = last - j;
            }
            if j < 0 || j > last {
                j = j.clamp(0, last);
                i = last - i;
            }
        }
        (i as u32, j as u32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SplitMix64;

    fn random_dir(r: &mut SplitMix64) -> Vec3 {
        let z = r.next_f64() * 2.0 - 1.0;
        let phi = r.next_f64() * std::f64::consts::TAU;
        let s = (1.0 - z * z).sqrt();
        Vec3::new(s * phi.cos(), s * phi.sin(), z)
    }

    fn close(a: Vec3, b: Vec3, tol: f64) -> bool {
        (a - b).length() < tol
    }

    #[test]
    fn full_sphere_round_trip() {
        let mut r = SplitMix64::new(1);
        for _ in 0..10_000 {
            let d = random_dir(&mut r);
            let uv = octa_encode(d);
            assert!((0.0..=1.0).contains(&uv[0]) && (0.0..=1.0).contains(&uv[1]));
            assert!(close(octa_decode(uv), d, 1e-12), "{d:?}");
        }
        for d in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
            assert!(close(octa_decode(octa_encode(d)), d, 1e-12), "{d:?}");
        }
    }

    #[test]
    fn hemisphere_round_trip_and_horizon_clamp() {
        let mut r = SplitMix64::new(2);
        for _ in 0..10_000 {
            let mut d = random_dir(&mut r);
            d.z = d.z.abs();
            assert!(close(hemi_octa_decode(hemi_octa_encode(d)), d, 1e-12));
        }
        // Below the horizon: the horizontal part survives, z snaps to 0.
        let below = Vec3::new(0.6, 0.0, -0.8);
        assert!(close(
            hemi_octa_decode(hemi_octa_encode(below)),
            Vec3::X,
            1e-12
        ));
        // The square's border is the horizon.
        assert!(hemi_octa_decode([0.0, 0.3]).z.abs() < 1e-12);
        assert!(close(hemi_octa_decode([0.5, 0.5]), Vec3::Z, 1e-15));
    }

    #[test]
    fn bin_centres_are_unit_and_their_own_nearest() {
        for v in [1, 2, 3, 8, 16] {
            for hemisphere in [false, true] {
                let g = ViewGrid::new(v, hemisphere);
                let dirs = g.directions();
                assert_eq!(dirs.len(), g.len());
                for j in 0..v {
                    for i in 0..v {
                        let d = g.direction(i, j);
                        assert_eq!(d, dirs[(j * v + i) as usize]);
                        assert!((d.length() - 1.0).abs() < 1e-14);
                        assert_eq!(g.nearest(d), (i, j), "v={v} hemi={hemisphere}");
                        if hemisphere {
                            assert!(d.z >= 0.0, "{d:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn full_grid_has_views_below_the_horizon() {
        let g = ViewGrid::new(8, false);
        let dirs = g.directions();
        let count = |f: &dyn Fn(f64) -> bool| dirs.iter().filter(|d| f(d.z)).count();
        // The lower hemisphere is the four corner triangles; at V = 8, 16
        // centres lie exactly on the diamond's edge, the horizon.
        assert_eq!(count(&|z| z > 0.0), 24);
        assert_eq!(count(&|z| z == 0.0), 16);
        assert_eq!(count(&|z| z < 0.0), 24);
    }

    #[test]
    fn bilinear_weights_sum_to_one_and_hit_the_centre() {
        let mut r = SplitMix64::new(3);
        for hemisphere in [false, true] {
            let g = ViewGrid::new(8, hemisphere);
            for _ in 0..2000 {
                let d = random_dir(&mut r);
                let w = g.bilinear(d);
                let s: f64 = w.iter().map(|c| c.1).sum();
                assert!((s - 1.0).abs() < 1e-12);
                assert!(w.iter().all(|c| c.1 >= 0.0 && c.0 .0 < 8 && c.0 .1 < 8));
            }
            // At a cell centre all the weight is on that cell.
            let w = g.bilinear(g.direction(3, 5));
            let on: f64 = w.iter().filter(|c| c.0 == (3, 5)).map(|c| c.1).sum();
            assert!((on - 1.0).abs() < 1e-9, "{w:?}");
        }
    }

    #[test]
    fn bilinear_across_the_fold_uses_the_mirrored_cell() {
        let g = ViewGrid::new(8, false);
        // Just inside the left edge at row 2: the cell across the edge is the
        // mirrored row, 8-1-2 = 5, still in column 0.
        let d = g.decode([0.01, 2.5 / 8.0]);
        let w = g.bilinear(d);
        assert!(w.iter().any(|c| c.0 == (0, 5) && c.1 > 0.0), "{w:?}");
        // The fold identifies edge points (0, v) and (0, 1 - v).
        assert!(close(g.decode([0.0, 0.3]), g.decode([0.0, 0.7]), 1e-15));
        assert!(close(g.decode([0.3, 1.0]), g.decode([0.7, 1.0]), 1e-15));
        // Around the -z corner the four cells that meet there are neighbours.
        let w = g.bilinear(-Vec3::Z);
        let mut cells: Vec<_> = w.iter().map(|c| c.0).collect();
        cells.sort();
        assert_eq!(cells, vec![(0, 0), (0, 7), (7, 0), (7, 7)]);
    }
}
