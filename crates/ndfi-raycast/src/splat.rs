//! Tile splatter: the sample grid is cut into tiles of about 32×32 samples;
//! for each tile the tree is walked nearest-first, every sphere that can touch
//! the tile is tested against the tile's samples it may cover, and a per-tile
//! z-buffer keeps the nearest (ties: lower particle index). Once a tile is
//! fully covered, subtrees behind its farthest sample are skipped. [`Persp`]
//! says how a box or sphere bounds on the image plane and how one sample
//! meets a sphere. Perspective views only: orthographic views use the
//! whole-view splatter of `ortho.rs`.

use crate::bvh::{Node, Prim};
use crate::camera::{Camera, PerspectiveCamera};
use crate::geom::{dot, f32v, grid_span, ray_sphere, surface_normal, V3};
use crate::sample::Strata;
use crate::scene::{Hit, Scene};

/// Samples per side of a tile (its z-buffer stays in L1).
const TILE_SAMPLES: u32 = 32;

/// Where something may appear: a nearest possible key and a closed range of
/// plane coordinates `[x0, x1] × [y0, y1]`.
struct Bound {
    near: f32,
    x: [f32; 2],
    y: [f32; 2],
}

/// Perspective: plane coordinates are `(x, y)` at unit distance along `f`;
/// key = ray distance `t`, computed exactly as the ray tracer does. Keys
/// order hits: smaller is nearer; `f32::INFINITY` is a miss.
struct Persp<'a> {
    basis: [V3; 3],
    eye: V3,
    cam: &'a PerspectiveCamera,
    dirs: &'a [V3],
    cols: usize,
}

impl Persp<'_> {
    /// Bound of a sphere (centre `c`, radius `r`, relative to `c` of the
    /// frame) on the plane: per axis, the two tangents from the eye.
    #[inline(always)]
    fn bound(&self, c: V3, r: f32) -> Option<Bound> {
        let oc = [c[0] - self.eye[0], c[1] - self.eye[1], c[2] - self.eye[2]];
        let [rt, up, om] = self.basis;
        let (x, y, z) = (dot(oc, rt), dot(oc, up), -dot(oc, om));
        let near = (dot(oc, oc).sqrt() - r).max(0.0);
        if z < -r {
            return None; // wholly behind the eye
        }
        let all = [f32::NEG_INFINITY, f32::INFINITY];
        if z <= r {
            return Some(Bound {
                near,
                x: all,
                y: all,
            });
        }
        let den = z * z - r * r;
        let axis = |a: f32| {
            let s = a * a + den;
            if s <= 0.0 {
                return all;
            }
            let h = r * s.sqrt();
            let (lo, hi) = ((a * z - h) / den, (a * z + h) / den);
            // Rounding margin; the exact per-sample test decides.
            let m = 1e-5 * (1.0 + lo.abs().max(hi.abs()));
            [lo - m, hi + m]
        };
        Some(Bound {
            near,
            x: axis(x),
            y: axis(y),
        })
    }

    /// Bound of a node's box, by its circumscribed sphere.
    #[inline]
    fn node(&self, n: &Node) -> Option<Bound> {
        let c = [0, 1, 2].map(|k| 0.5 * (n.lo[k] + n.hi[k]));
        let e = [0, 1, 2].map(|k| 0.5 * (n.hi[k] - n.lo[k]));
        self.bound(c, dot(e, e).sqrt())
    }

    /// Bound of sphere `p`.
    #[inline]
    fn sphere(&self, p: &Prim) -> Option<Bound> {
        self.bound(p.c, p.r)
    }

    /// Key of sample (`col`, `row`) of the tile on `p`.
    #[inline]
    fn key(&self, p: &Prim, col: usize, row: usize) -> f32 {
        ray_sphere(self.eye, self.dirs[row * self.cols + col], p).unwrap_or(f32::INFINITY)
    }

    fn hit(&self, p: &Prim, col: usize, row: usize, key: f32) -> Hit {
        let d = self.dirs[row * self.cols + col];
        let normal = surface_normal(self.eye, d, key, p);
        Hit {
            t: key,
            particle: p.id,
            normal,
            view_normal: self.cam.basis.to_view(normal),
        }
    }
}

/// Per-call scratch: plane coordinates of the tile's sample columns and rows,
/// perspective directions, and the z-buffer.
#[derive(Default)]
struct Tile {
    xs: Vec<f32>,
    ys: Vec<f32>,
    dirs: Vec<V3>,
    key: Vec<f32>,
    slot: Vec<u32>,
    /// Particle id of each sample's current winner (for tie-breaks without a gather).
    win: Vec<u32>,
}

/// Pixels per side of a tile at `s` samples per side.
pub(crate) fn tile_pixels(s: u32) -> u32 {
    (TILE_SAMPLES / s).max(1)
}

/// The tile-splatting implementation of [`Scene::trace_rows`] for
/// perspective views (`cam` is `persp`).
pub(crate) fn splat_rows(
    scene: &Scene,
    cam: &Camera,
    persp: &PerspectiveCamera,
    strata: Strata,
    rows: std::ops::Range<u32>,
    sink: &mut impl FnMut(u32, u32, &[Option<Hit>]),
) {
    let s = strata.per_side();
    let tp = tile_pixels(s);
    let mut tile = Tile::default();
    let basis = cam.basis();
    let b32 = [f32v(basis.right), f32v(basis.up), f32v(basis.omega)];
    let mut hits = vec![None; (s * s) as usize];
    let mut ty = rows.start;
    while ty < rows.end {
        let th = tp.min(rows.end - ty);
        let mut tx = 0;
        while tx < cam.width() {
            let tw = tp.min(cam.width() - tx);
            // Sample positions, through the camera's one mapping.
            let px = |c: u32| (tx + c / s) as f64 + strata.offset(c % s);
            let py = |r: u32| (ty + r / s) as f64 + strata.offset(r % s);
            let (cols, nrows) = ((tw * s) as usize, (th * s) as usize);
            tile.xs.clear();
            tile.ys.clear();
            tile.xs
                .extend((0..tw * s).map(|c| cam.plane_xy(px(c), 0.0).0 as f32));
            tile.ys
                .extend((0..th * s).map(|r| cam.plane_xy(0.0, py(r)).1 as f32));
            tile.key.clear();
            tile.key.resize(cols * nrows, f32::INFINITY);
            tile.slot.clear();
            tile.slot.resize(cols * nrows, u32::MAX);
            tile.win.clear();
            tile.win.resize(cols * nrows, u32::MAX);
            let Tile {
                xs,
                ys,
                dirs,
                key,
                slot,
                win,
            } = &mut tile;
            dirs.clear();
            // The directions `Camera::ray` gives, from per-row/column plane coordinates.
            let cx: Vec<f64> = (0..tw * s).map(|c| cam.plane_xy(px(c), 0.0).0).collect();
            for r in 0..th * s {
                let y = cam.plane_xy(0.0, py(r)).1;
                dirs.extend(cx.iter().map(|&x| persp.dir(x, y)));
            }
            let eye = cam.ray(0.0, 0.0).origin;
            let k = Persp {
                basis: b32,
                eye,
                cam: persp,
                dirs,
                cols,
            };
            splat_tile(scene, &k, xs, ys, key, slot, win);
            for ppy in 0..th {
                for ppx in 0..tw {
                    for (i, h) in hits.iter_mut().enumerate() {
                        let i = i as u32;
                        let (c, r) = ((ppx * s + i % s) as usize, (ppy * s + i / s) as usize);
                        let sl = slot[r * cols + c];
                        *h = (sl != u32::MAX)
                            .then(|| k.hit(&scene.prims[sl as usize], c, r, key[r * cols + c]));
                    }
                    sink(tx + ppx, ty + ppy, &hits);
                }
            }
            tx += tw;
        }
        ty += th;
    }
}

/// Fills `key`/`slot` (row-major over `xs × ys`) with the nearest sphere per
/// sample. Inlined, with [`Persp::bound`]: out of line (as they fell once
/// the kernel was no longer a type parameter) the perspective render took
/// 8% longer.
#[inline(always)]
fn splat_tile(
    scene: &Scene,
    k: &Persp,
    xs: &[f32],
    ys: &[f32],
    key: &mut [f32],
    slot: &mut [u32],
    win: &mut [u32],
) {
    let (cols, rows) = (xs.len(), ys.len());
    if scene.nodes.is_empty() || cols == 0 || rows == 0 {
        return;
    }
    let (x0, x1) = (xs[0], xs[cols - 1]);
    let (y1, y0) = (ys[0], ys[rows - 1]);
    let dx = if cols > 1 {
        (x1 - x0) / (cols - 1) as f32
    } else {
        1.0
    };
    let dy = if rows > 1 {
        (y1 - y0) / (rows - 1) as f32
    } else {
        1.0
    };
    let (inv_dx, inv_dy) = (1.0 / dx, 1.0 / dy);
    let overlaps = |b: &Bound| b.x[1] >= x0 && b.x[0] <= x1 && b.y[1] >= y0 && b.y[0] <= y1;

    let mut empty = cols * rows;
    // Farthest key of each full row (INFINITY while a row has a gap) and of
    // the whole tile: they only shrink, and cull rows, spheres and subtrees
    // behind them. A row is rescanned only when its farthest sample improved.
    let mut row_empty = vec![cols; rows];
    let mut row_far = vec![f32::INFINITY; rows];
    let mut dirty = vec![false; rows];
    let mut far = f32::INFINITY;
    let mut stack = [(0u32, 0.0f32); 64];
    let mut sp = 0;
    let mut cur = k
        .node(&scene.nodes[0])
        .filter(overlaps)
        .map(|b| (0u32, b.near));
    // Next node: the near child just chosen, else the latest deferred one
    // that is not hidden.
    while let Some((ni, near)) = cur.take().or_else(|| {
        while sp > 0 {
            sp -= 1;
            if stack[sp].1 <= far {
                return Some(stack[sp]);
            }
        }
        None
    }) {
        if near > far {
            continue;
        }
        let node = &scene.nodes[ni as usize];
        let Some((first, count)) = node.leaf() else {
            let (l, r) = (ni + 1, ni + node.a);
            let bl = k
                .node(&scene.nodes[l as usize])
                .filter(|b| overlaps(b) && b.near <= far);
            let br = k
                .node(&scene.nodes[r as usize])
                .filter(|b| overlaps(b) && b.near <= far);
            cur = match (bl, br) {
                (Some(a), Some(b)) => {
                    let (n, f) = if a.near <= b.near {
                        ((l, a.near), (r, b.near))
                    } else {
                        ((r, b.near), (l, a.near))
                    };
                    stack[sp] = f;
                    sp += 1;
                    Some(n)
                }
                (Some(a), None) => Some((l, a.near)),
                (None, Some(b)) => Some((r, b.near)),
                (None, None) => None,
            };
            continue;
        };
        let mut changed = false;
        for (j, p) in scene.prims[first..first + count].iter().enumerate() {
            let Some(b) = k.sphere(p).filter(|b| b.near <= far) else {
                continue;
            };
            // Conservative index ranges (one sample of slack), then the exact test.
            let Some((r0, r1)) = grid_span(y1 - b.y[1], y1 - b.y[0], 0.0, inv_dy, rows) else {
                continue;
            };
            let Some((c0, c1)) = grid_span(b.x[0], b.x[1], x0, inv_dx, cols) else {
                continue;
            };
            let me = (first + j) as u32;
            for row in r0..=r1 {
                if b.near > row_far[row] {
                    continue;
                }
                let (krow, srow, wrow) = (
                    &mut key[row * cols..][..cols],
                    &mut slot[row * cols..][..cols],
                    &mut win[row * cols..][..cols],
                );
                let rf = row_far[row];
                // Branch-free so the compiler can vectorise the span.
                let (mut filled, mut nearer_far) = (0usize, false);
                for col in c0..=c1 {
                    let z = k.key(p, col, row);
                    let cur = krow[col];
                    let wins = z < cur || (z == cur && z != f32::INFINITY && p.id < wrow[col]);
                    filled += (wins && cur == f32::INFINITY) as usize;
                    nearer_far |= wins && cur >= rf;
                    krow[col] = if wins { z } else { cur };
                    srow[col] = if wins { me } else { srow[col] };
                    wrow[col] = if wins { p.id } else { wrow[col] };
                }
                empty -= filled;
                row_empty[row] -= filled;
                // The row's farthest sample may have moved nearer.
                if nearer_far && row_empty[row] == 0 {
                    dirty[row] = true;
                    changed = true;
                }
            }
        }
        if changed {
            for (row, d) in dirty.iter_mut().enumerate() {
                if *d {
                    row_far[row] = key[row * cols..][..cols]
                        .iter()
                        .copied()
                        .fold(f32::NEG_INFINITY, f32::max);
                    *d = false;
                }
            }
            if empty == 0 {
                far = row_far.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            }
        }
    }
}
