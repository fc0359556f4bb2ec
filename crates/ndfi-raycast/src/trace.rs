use std::ops::Range;

use ndfi_math::Vec3;
use ndfi_particles::{BoundingSphere, ParticleSet};
use rayon::prelude::*;

use crate::bvh::{self, Node, Prim};
use crate::camera::{Camera, OrthoCamera, Ray};
use crate::sample::sample_offset;

/// The first sphere a sample's ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the unit ray from its origin (orthographic: the plane
    /// `ω·x = R` relative to `c`; perspective: the eye).
    pub t: f32,
    /// Index of the particle in the set the scene was built from.
    pub particle: u32,
    /// Unit surface normal, world axes.
    pub normal: Vec3,
    /// The same normal in the view basis, `(n·right, n·up', n·ω)`. For
    /// orthographic views it is computed directly as DESIGN §3's
    /// `(d_x/r, d_y/r, sqrt(1 − |d|²/r²))` from the sample's offset `d` to the
    /// sphere centre, so `z ≥ 0` and the bake's bins see exact normals.
    pub view_normal: Vec3,
}

/// Spheres relative to the frame centre, with their acceleration structure.
/// Building is parallel; queries never fail.
pub struct Scene {
    frame: BoundingSphere,
    prims: Vec<Prim>,
    nodes: Vec<Node>,
}

/// Samples per side of an orthographic splat tile (its z-buffer stays in L1).
const TILE_SAMPLES: u32 = 32;

impl Scene {
    /// Builds over every particle, framed by `set.bounding_sphere()`.
    pub fn new(set: &ParticleSet) -> Scene {
        Scene::with_frame(set, set.bounding_sphere())
    }

    /// Builds with an explicit frame (its centre is the coordinate origin of
    /// all rays and must be the cameras' frame centre).
    pub fn with_frame(set: &ParticleSet, frame: BoundingSphere) -> Scene {
        let radii = set.radii();
        let c = frame.center;
        // Offsets are taken in f64 so far-away datasets keep their precision.
        let mut prims: Vec<Prim> = (0..set.len())
            .into_par_iter()
            .map(|i| Prim {
                c: [
                    (set.x[i] as f64 - c.x) as f32,
                    (set.y[i] as f64 - c.y) as f32,
                    (set.z[i] as f64 - c.z) as f32,
                ],
                r: radii[i],
                id: i as u32,
            })
            .collect();
        let nodes = bvh::build(&mut prims);
        Scene {
            frame,
            prims,
            nodes,
        }
    }

    pub fn frame(&self) -> BoundingSphere {
        self.frame
    }

    pub fn len(&self) -> usize {
        self.prims.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// Bytes held by the spheres and the tree.
    pub fn memory_bytes(&self) -> usize {
        self.prims.capacity() * std::mem::size_of::<Prim>()
            + self.nodes.capacity() * std::mem::size_of::<Node>()
    }

    /// Nearest entering intersection with `t > 0` as `(t, prim slot)`; equal
    /// `t` goes to the lower particle index. A ray starting inside a sphere
    /// does not see that sphere.
    fn intersect(&self, ray: &Ray) -> Option<(f32, usize)> {
        if self.nodes.is_empty() {
            return None;
        }
        let (o, d) = (ray.origin, ray.dir);
        let inv = d.map(|v| 1.0 / v);
        let mut best: Option<(f32, usize)> = None;
        let mut best_t = f32::INFINITY;
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            let (mut t0, mut t1) = (0.0f32, best_t);
            for k in 0..3 {
                let (a, b) = ((node.lo[k] - o[k]) * inv[k], (node.hi[k] - o[k]) * inv[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            if t0 > t1 {
                continue;
            }
            if let Some((first, count)) = node.leaf() {
                for (slot, p) in self.prims[first..first + count].iter().enumerate() {
                    let oc = [p.c[0] - o[0], p.c[1] - o[1], p.c[2] - o[2]];
                    let b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
                    // Perpendicular offset first: stable when the sphere is far.
                    let l = [oc[0] - b * d[0], oc[1] - b * d[1], oc[2] - b * d[2]];
                    let disc = p.r * p.r - (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]);
                    if disc < 0.0 {
                        continue;
                    }
                    let t = b - disc.sqrt();
                    if t > 0.0
                        && (t < best_t
                            || (t == best_t && best.is_some_and(|(_, s)| p.id < self.prims[s].id)))
                    {
                        best_t = t;
                        best = Some((t, first + slot));
                    }
                }
            } else {
                let (left, right) = (stack[sp] + 1, stack[sp] + node.a);
                let (near, far) = if d[node.b as usize] >= 0.0 {
                    (left, right)
                } else {
                    (right, left)
                };
                stack[sp] = far;
                stack[sp + 1] = near;
                sp += 2;
            }
        }
        best
    }

    /// The first hit of one ray, with normals; `basis` is the camera's.
    pub fn trace_ray(&self, ray: &Ray, cam: &Camera) -> Option<Hit> {
        let (t, slot) = self.intersect(ray)?;
        let p = &self.prims[slot];
        let q = [0, 1, 2].map(|k| (ray.origin[k] + t * ray.dir[k] - p.c[k]) as f64);
        let normal = Vec3::new(q[0], q[1], q[2]).normalize();
        Some(Hit {
            t,
            particle: p.id,
            normal,
            view_normal: cam.basis().to_view(normal),
        })
    }

    /// THE sample loop every consumer uses (supersampled render, NDF bake).
    /// For each pixel of rows `rows` (all columns) it calls
    /// `sink(x, y, hits)` once with the pixel's `S²` first hits, `hits[k]`
    /// belonging to sample `k` of [`crate::sample_offsets`]. Pixels arrive
    /// grouped in small tiles, in a fixed order; results depend only on the
    /// scene, camera, `s` and pixel, never on how callers split rows across
    /// threads. Orthographic cameras use the tile splatter, perspective ones
    /// trace rays through the tree.
    pub fn trace_rows(
        &self,
        cam: &Camera,
        s: u32,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[Option<Hit>]),
    ) {
        match cam {
            Camera::Ortho(o) => self.splat_rows(cam, o, s, rows, sink),
            Camera::Perspective(_) => self.trace_rows_by_rays(cam, s, rows, sink),
        }
    }

    /// [`Self::trace_rows`] by one ray per sample through the tree, for
    /// either camera; the reference path the splatter is tested against.
    pub fn trace_rows_by_rays(
        &self,
        cam: &Camera,
        s: u32,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[Option<Hit>]),
    ) {
        let mut hits = vec![None; (s * s) as usize];
        for y in rows {
            for x in 0..cam.width() {
                for (k, h) in hits.iter_mut().enumerate() {
                    let (ox, oy) = sample_offset(s, k as u32);
                    *h = self.trace_ray(&cam.ray(x as f64 + ox, y as f64 + oy), cam);
                }
                sink(x, y, &hits);
            }
        }
    }

    /// Pixels per side of a splat tile at `s` samples per side.
    pub fn tile_pixels(s: u32) -> u32 {
        (TILE_SAMPLES / s).max(1)
    }

    fn splat_rows(
        &self,
        cam: &Camera,
        o: &OrthoCamera,
        s: u32,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[Option<Hit>]),
    ) {
        let tp = Self::tile_pixels(s);
        let n_side = (tp * s) as usize;
        let mut tile = Tile {
            us: Vec::with_capacity(n_side),
            vs: Vec::with_capacity(n_side),
            z: vec![f32::NEG_INFINITY; n_side * n_side],
            slot: vec![u32::MAX; n_side * n_side],
        };
        let f = |v: Vec3| [v.x as f32, v.y as f32, v.z as f32];
        let basis = [f(o.basis.right), f(o.basis.up), f(o.basis.omega)];
        let plane = o.frame.radius as f32;
        let mut hits = vec![None; (s * s) as usize];
        let mut ty = rows.start;
        while ty < rows.end {
            let th = tp.min(rows.end - ty);
            let mut tx = 0;
            while tx < cam.width() {
                let tw = tp.min(cam.width() - tx);
                // Sample positions of this tile, through the camera's one mapping.
                tile.us.clear();
                tile.vs.clear();
                for c in 0..tw * s {
                    let (ox, _) = sample_offset(s, c % s);
                    let (u, _) = cam
                        .ortho_sample_uv((tx + c / s) as f64 + ox, 0.0)
                        .expect("ortho");
                    tile.us.push(u as f32);
                }
                for r in 0..th * s {
                    let (_, oy) = sample_offset(s, (r % s) * s);
                    let (_, v) = cam
                        .ortho_sample_uv(0.0, (ty + r / s) as f64 + oy)
                        .expect("ortho");
                    tile.vs.push(v as f32);
                }
                self.splat_tile(&basis, &mut tile);
                let cols = tile.us.len();
                for py in 0..th {
                    for px in 0..tw {
                        for (k, h) in hits.iter_mut().enumerate() {
                            let k = k as u32;
                            let (c, r) = ((px * s + k % s) as usize, (py * s + k / s) as usize);
                            let slot = tile.slot[r * cols + c];
                            *h = (slot != u32::MAX).then(|| {
                                let p = &self.prims[slot as usize];
                                let nv = ortho_view_normal(&basis, p, tile.us[c], tile.vs[r]);
                                let z = tile.z[r * cols + c];
                                let view_normal =
                                    Vec3::new(nv[0] as f64, nv[1] as f64, nv[2] as f64);
                                Hit {
                                    t: plane - z,
                                    particle: p.id,
                                    normal: o.basis.to_world(view_normal).normalize(),
                                    view_normal,
                                }
                            });
                        }
                        sink(tx + px, ty + py, &hits);
                    }
                }
                tx += tw;
            }
            ty += th;
        }
    }

    /// Z-buffers every sphere whose footprint meets the tile, nearest first
    /// through the tree, skipping subtrees behind a fully covered tile.
    fn splat_tile(&self, basis: &[[f32; 3]; 3], tile: &mut Tile) {
        let (cols, rows) = (tile.us.len(), tile.vs.len());
        let n = cols * rows;
        tile.z[..n].fill(f32::NEG_INFINITY);
        tile.slot[..n].fill(u32::MAX);
        if self.nodes.is_empty() || n == 0 {
            return;
        }
        let (z, slot) = (&mut tile.z[..n], &mut tile.slot[..n]);
        let (us, vs) = (&tile.us[..], &tile.vs[..]);
        let (umin, umax) = (us[0], us[cols - 1]);
        let (vmax, vmin) = (vs[0], vs[rows - 1]);
        let du = if cols > 1 {
            (us[cols - 1] - us[0]) / (cols - 1) as f32
        } else {
            1.0
        };
        let dv = if rows > 1 {
            (vs[0] - vs[rows - 1]) / (rows - 1) as f32
        } else {
            1.0
        };
        let [rt, up, om] = *basis;
        let abs = |a: [f32; 3]| a.map(f32::abs);
        let (art, aup, aom) = (abs(rt), abs(up), abs(om));
        let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

        let mut empty = n;
        // Depth of the farthest hit once the tile is full; only ever grows.
        let mut zfloor = f32::NEG_INFINITY;
        let mut stale = 0u32;
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let ni = stack[sp];
            let node = &self.nodes[ni as usize];
            let c = [0, 1, 2].map(|k| 0.5 * (node.lo[k] + node.hi[k]));
            let e = [0, 1, 2].map(|k| 0.5 * (node.hi[k] - node.lo[k]));
            let (cu, eu) = (dot(c, rt), dot(e, art));
            let (cv, ev) = (dot(c, up), dot(e, aup));
            if cu + eu < umin || cu - eu > umax || cv + ev < vmin || cv - ev > vmax {
                continue;
            }
            if dot(c, om) + dot(e, aom) < zfloor {
                continue;
            }
            if let Some((first, count)) = node.leaf() {
                let mut changed = false;
                for (k, p) in self.prims[first..first + count].iter().enumerate() {
                    let (pu, pv, pz) = (dot(p.c, rt), dot(p.c, up), dot(p.c, om));
                    let r = p.r;
                    if pz + r < zfloor {
                        continue;
                    }
                    // Conservative index ranges, then the exact disc test.
                    let c0 = (((pu - r - umin) / du).floor() as i64).max(0) as usize;
                    let c1 = (((pu + r - umin) / du).ceil() as i64).min(cols as i64 - 1);
                    let r0 = (((vmax - (pv + r)) / dv).floor() as i64).max(0) as usize;
                    let r1 = (((vmax - (pv - r)) / dv).ceil() as i64).min(rows as i64 - 1);
                    if c1 < c0 as i64 || r1 < r0 as i64 {
                        continue;
                    }
                    let (c1, r1) = (c1 as usize, r1 as usize);
                    let r2 = r * r;
                    let id = p.id;
                    let me = (first + k) as u32;
                    for (row, &v) in vs.iter().enumerate().take(r1 + 1).skip(r0) {
                        let dy = v - pv;
                        let dy2 = dy * dy;
                        if dy2 >= r2 {
                            continue;
                        }
                        let (zrow, srow) = (
                            &mut z[row * cols..][..cols],
                            &mut slot[row * cols..][..cols],
                        );
                        for (col, &u) in us.iter().enumerate().take(c1 + 1).skip(c0) {
                            let dx = u - pu;
                            let d2 = dx * dx + dy2;
                            if d2 >= r2 {
                                continue;
                            }
                            let zz = pz + (r2 - d2).sqrt();
                            let cur = zrow[col];
                            if zz > cur || (zz == cur && id < self.prims[srow[col] as usize].id) {
                                if cur == f32::NEG_INFINITY {
                                    empty -= 1;
                                }
                                zrow[col] = zz;
                                srow[col] = me;
                                changed = true;
                            }
                        }
                    }
                }
                if empty == 0 && changed {
                    stale += 1;
                    if zfloor == f32::NEG_INFINITY || stale >= 8 {
                        zfloor = z.iter().copied().fold(f32::INFINITY, f32::min);
                        stale = 0;
                    }
                }
            } else {
                // Nearer child (larger ω extent) popped first.
                let (left, right) = (ni + 1, ni + node.a);
                let front = |j: u32| {
                    let m = &self.nodes[j as usize];
                    let c = [0, 1, 2].map(|k| 0.5 * (m.lo[k] + m.hi[k]));
                    let e = [0, 1, 2].map(|k| 0.5 * (m.hi[k] - m.lo[k]));
                    dot(c, om) + dot(e, aom)
                };
                let (near, far) = if front(left) >= front(right) {
                    (left, right)
                } else {
                    (right, left)
                };
                stack[sp] = far;
                stack[sp + 1] = near;
                sp += 2;
            }
        }
    }
}

/// Per-call scratch of the splatter: sample coordinates and the z-buffer.
struct Tile {
    us: Vec<f32>,
    vs: Vec<f32>,
    /// `ω`-depth of the nearest surface (larger is nearer), `-inf` if empty.
    z: Vec<f32>,
    slot: Vec<u32>,
}

/// DESIGN §3: `n = (d_x/r, d_y/r, sqrt(1 − |d|²/r²))`.
#[inline]
fn ortho_view_normal(basis: &[[f32; 3]; 3], p: &Prim, u: f32, v: f32) -> [f32; 3] {
    let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (dx, dy) = (
        (u - dot(p.c, basis[0])) / p.r,
        (v - dot(p.c, basis[1])) / p.r,
    );
    [dx, dy, (1.0 - dx * dx - dy * dy).max(0.0).sqrt()]
}
