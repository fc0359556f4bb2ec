//! Tile splatter: the sample grid is cut into tiles of about 32×32 samples;
//! for each tile the tree is walked nearest-first, every sphere that can touch
//! the tile is tested against the tile's samples it may cover, and a per-tile
//! z-buffer keeps the nearest (ties: lower particle index). Once a tile is
//! fully covered, subtrees behind its farthest sample are skipped. The
//! [`Kernel`] says how a box or sphere bounds in the image plane and how one
//! sample meets a sphere. Perspective views only: orthographic views use the
//! whole-view splatter of `ortho.rs`.

use ndfi_math::Vec3;

use crate::bvh::{Node, Prim};
use crate::camera::{Camera, PerspectiveCamera};
use crate::sample::sample_offset;
use crate::trace::{Hit, Scene};

/// Samples per side of a tile (its z-buffer stays in L1).
pub(crate) const TILE_SAMPLES: u32 = 32;

type V3 = [f32; 3];

#[inline]
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn f32v(v: Vec3) -> V3 {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Where something may appear: a nearest possible key and a closed range of
/// plane coordinates `[x0, x1] × [y0, y1]`.
struct Bound {
    near: f32,
    /// A sphere's centre in the kernel's own frame (orthographic: `(u, v,
    /// ω-depth)`; perspective: relative to the eye), reused per sample.
    at: V3,
    x: [f32; 2],
    y: [f32; 2],
}

/// Keys order hits: smaller is nearer; `f32::INFINITY` is a miss.
trait Kernel {
    fn node(&self, n: &Node) -> Option<Bound>;
    fn sphere(&self, p: &Prim) -> Option<Bound>;
    /// Key of sample (`col`, `row`) of the tile on `p`.
    fn key(&self, p: &Prim, at: V3, col: usize, row: usize) -> f32;
    fn hit(&self, p: &Prim, col: usize, row: usize, key: f32) -> Hit;
    /// Plane x-range of `p` on sample row `row` (default: its whole bound).
    #[inline]
    fn row_x(&self, _p: &Prim, b: &Bound, _row: usize) -> Option<[f32; 2]> {
        Some(b.x)
    }
}

/// Indices `i` of a uniform grid `origin + i·step` (`n` points) whose
/// position may lie in `[lo, hi]` (`inv_step = 1/step`), with one point of slack on each side for
/// rounding (the exact per-sample test decides). Truncating casts, no libm.
#[inline(always)]
pub(crate) fn grid_span(
    lo: f32,
    hi: f32,
    origin: f32,
    inv_step: f32,
    n: usize,
) -> Option<(usize, usize)> {
    let (a, b, meets) = grid_cells(lo, hi, origin, inv_step, n);
    meets.then_some((a as usize, b as usize))
}

/// [`grid_span`] without a branch, for lane loops that vectorise: its first
/// and last index (as `i32`: the grid has fewer than 2³¹ points) and
/// whether the range meets the grid at all (the indices mean nothing if not).
#[inline(always)]
pub(crate) fn grid_cells(
    lo: f32,
    hi: f32,
    origin: f32,
    inv_step: f32,
    n: usize,
) -> (i32, i32, bool) {
    debug_assert!(n > 0 && n < 1 << 31);
    let (a, b) = ((lo - origin) * inv_step, (hi - origin) * inv_step);
    let top = n as f32;
    // Clamped into `[0, n]` by selects (NaN becomes 0), so the plain
    // truncating conversion is exact; `as` would add a saturation sequence
    // per bound, which showed in profiles.
    let cell = |t: f32| {
        let t = if t > 0.0 { t } else { 0.0 };
        let t = if t < top { t } else { top };
        // SAFETY: `t` is in `[0, n]` with `n < 2³¹`.
        unsafe { t.to_int_unchecked::<i32>() }
    };
    (
        cell(a),
        (cell(b) + 1).min(n as i32 - 1),
        (b >= -1.0) & (a <= top),
    )
}

/// Perspective: plane coordinates are `(x, y)` at unit distance along `f`;
/// key = ray distance `t`, computed exactly as the ray tracer does.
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
    #[inline]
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
                at: oc,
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
            at: oc,
            x: axis(x),
            y: axis(y),
        })
    }
}

impl Kernel for Persp<'_> {
    #[inline]
    fn node(&self, n: &Node) -> Option<Bound> {
        let c = [0, 1, 2].map(|k| 0.5 * (n.lo[k] + n.hi[k]));
        let e = [0, 1, 2].map(|k| 0.5 * (n.hi[k] - n.lo[k]));
        self.bound(c, dot(e, e).sqrt())
    }
    #[inline]
    fn sphere(&self, p: &Prim) -> Option<Bound> {
        self.bound(p.c, p.r)
    }
    #[inline]
    fn key(&self, p: &Prim, _at: V3, col: usize, row: usize) -> f32 {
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

/// Entering intersection `t > 0` of a unit ray with a sphere; the one formula
/// both the ray tracer and the perspective splatter use.
#[inline]
pub(crate) fn ray_sphere(o: V3, d: V3, p: &Prim) -> Option<f32> {
    let oc = [p.c[0] - o[0], p.c[1] - o[1], p.c[2] - o[2]];
    let b = dot(oc, d);
    // Perpendicular offset first: stable when the sphere is far.
    let l = [oc[0] - b * d[0], oc[1] - b * d[1], oc[2] - b * d[2]];
    let disc = p.r * p.r - dot(l, l);
    if disc < 0.0 {
        return None;
    }
    let t = b - disc.sqrt();
    (t > 0.0).then_some(t)
}

/// Unit normal at the hit `o + t·d` of sphere `p`.
#[inline]
pub(crate) fn surface_normal(o: V3, d: V3, t: f32, p: &Prim) -> Vec3 {
    let q = [0, 1, 2].map(|k| (o[k] + t * d[k] - p.c[k]) as f64);
    Vec3::new(q[0], q[1], q[2]).normalize()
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

pub(crate) fn tile_pixels(s: u32) -> u32 {
    (TILE_SAMPLES / s).max(1)
}

/// The tile-splatting implementation of [`Scene::trace_rows`] for
/// perspective views (`cam` is `persp`).
pub(crate) fn splat_rows(
    scene: &Scene,
    cam: &Camera,
    persp: &PerspectiveCamera,
    s: u32,
    rows: std::ops::Range<u32>,
    sink: &mut impl FnMut(u32, u32, &[Option<Hit>]),
) {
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
            let px = |c: u32| (tx + c / s) as f64 + sample_offset(s, c % s).0;
            let py = |r: u32| (ty + r / s) as f64 + sample_offset(s, (r % s) * s).1;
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
            let mut emit = |k: &dyn Fn(&Prim, usize, usize, f32) -> Hit,
                            key: &[f32],
                            slot: &[u32]| {
                for ppy in 0..th {
                    for ppx in 0..tw {
                        for (i, h) in hits.iter_mut().enumerate() {
                            let i = i as u32;
                            let (c, r) = ((ppx * s + i % s) as usize, (ppy * s + i / s) as usize);
                            let sl = slot[r * cols + c];
                            *h = (sl != u32::MAX)
                                .then(|| k(&scene.prims[sl as usize], c, r, key[r * cols + c]));
                        }
                        sink(tx + ppx, ty + ppy, &hits);
                    }
                }
            };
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
            emit(&|p, c, r, t| k.hit(p, c, r, t), key, slot);
            tx += tw;
        }
        ty += th;
    }
}

/// Fills `key`/`slot` (row-major over `xs × ys`) with the nearest sphere per sample.
fn splat_tile<K: Kernel>(
    scene: &Scene,
    k: &K,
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
            if grid_span(b.x[0], b.x[1], x0, inv_dx, cols).is_none() {
                continue;
            }
            let me = (first + j) as u32;
            for row in r0..=r1 {
                if b.near > row_far[row] {
                    continue;
                }
                let Some(xr) = k.row_x(p, &b, row) else {
                    continue;
                };
                let Some((c0, c1)) = grid_span(xr[0], xr[1], x0, inv_dx, cols) else {
                    continue;
                };
                let (krow, srow, wrow) = (
                    &mut key[row * cols..][..cols],
                    &mut slot[row * cols..][..cols],
                    &mut win[row * cols..][..cols],
                );
                let rf = row_far[row];
                // Branch-free so the compiler can vectorise the span.
                let (mut filled, mut nearer_far) = (0usize, false);
                for col in c0..=c1 {
                    let z = k.key(p, b.at, col, row);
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
