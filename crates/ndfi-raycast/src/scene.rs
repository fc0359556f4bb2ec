//! The scene: the spheres relative to the frame centre in tree order, with
//! their tree and clusters, and first-hit queries by single rays.

use std::ops::Range;

use ndfi_math::Vec3;
use ndfi_particles::{BoundingSphere, ParticleSet};
use rayon::prelude::*;

use crate::bvh::{self, Cluster, Node, Prim};
use crate::camera::{Camera, Ray};
use crate::geom::{ray_sphere, surface_normal};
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
    /// orthographic views it is computed directly as docs/design.md §3's
    /// `(d_x/r, d_y/r, sqrt(1 − |d|²/r²))` from the sample's offset `d` to the
    /// sphere centre, so `z ≥ 0` and the bake's bins see exact normals.
    pub view_normal: Vec3,
}

/// One sample of a view as the depth test left it: what compositing the
/// views of several scenes (the shares of one dataset) needs. The nearest
/// of several scenes' samples by `(key, id)` is the sample one scene of all
/// their spheres gives, bit for bit: keys and normals are functions of the
/// sample and the winning sphere alone, and equal keys go to the lower id
/// in both.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Depth {
    /// Depth-test key, lower is nearer (orthographic: the surface point's
    /// `-ω` depth relative to the frame centre; perspective: the distance
    /// from the eye); `INFINITY` for a miss.
    pub key: f32,
    /// Particle index of the winner (its global id), `u32::MAX` for a miss.
    pub id: u32,
    /// View-plane normal `(n_x, n_y)` of the hit, as
    /// [`crate::Sampler::view_normals`] gives it; zeros for a miss.
    pub normal: [f32; 2],
}

impl Depth {
    pub const MISS: Depth = Depth {
        key: f32::INFINITY,
        id: u32::MAX,
        normal: [0.0; 2],
    };

    pub fn is_hit(&self) -> bool {
        self.key != f32::INFINITY
    }

    /// Whether this sample wins over `other`: nearer, or as near with the
    /// lower id.
    #[inline]
    pub fn wins_over(&self, other: &Depth) -> bool {
        self.key < other.key || (self.key == other.key && self.id < other.id)
    }
}

/// Entry distance of the ray `o + t·d` (`inv = 1/d`) into a node's box, if
/// it enters at some `0 ≤ t ≤ tmax`.
#[inline]
fn box_entry(n: &Node, o: [f32; 3], inv: [f32; 3], tmax: f32) -> Option<f32> {
    let (mut t0, mut t1) = (0.0f32, tmax);
    for k in 0..3 {
        let (a, b) = ((n.lo[k] - o[k]) * inv[k], (n.hi[k] - o[k]) * inv[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1).then_some(t0)
}

/// Most spheres in one [`Cluster`]: small enough that hidden ones cost
/// little, large enough that culling them per band is cheap.
pub(crate) const CLUSTER: usize = 64;

/// Spheres relative to the frame centre, with their acceleration structure.
/// Building is parallel; queries never fail.
pub struct Scene {
    frame: BoundingSphere,
    /// In tree order.
    pub(crate) prims: Vec<Prim>,
    pub(crate) nodes: Vec<Node>,
    /// Small subtrees tiling `prims`: the orthographic splatter's units of culling.
    pub(crate) clusters: Vec<Cluster>,
    /// The id of the set's first particle (a share's offset in the whole).
    pub(crate) first_id: u32,
    /// `prims` slot of each particle, by `id − first_id`: what a query that
    /// starts on a known particle (an occlusion ray) looks its sphere up by.
    pub(crate) slots: Vec<u32>,
}

impl Scene {
    /// Builds over every particle, framed by `set.bounding_sphere()`.
    pub fn new(set: &ParticleSet) -> Scene {
        Scene::with_frame(set, set.bounding_sphere())
    }

    /// Builds with an explicit frame (its centre is the coordinate origin of
    /// all rays and must be the cameras' frame centre).
    pub fn with_frame(set: &ParticleSet, frame: BoundingSphere) -> Scene {
        Scene::with_frame_ids(set, frame, 0)
    }

    /// [`Self::with_frame`] of one share of a larger dataset: particle `i`
    /// of `set` is particle `first_id + i` of the whole, and hits name it so
    /// (ties between equally near spheres go to the lower of these ids).
    ///
    /// # Panics
    /// If an id would not fit in `u32`.
    pub fn with_frame_ids(set: &ParticleSet, frame: BoundingSphere, first_id: u32) -> Scene {
        assert!(
            first_id as u64 + set.len() as u64 <= u32::MAX as u64,
            "particle ids fit in u32"
        );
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
                id: first_id + i as u32,
            })
            .collect();
        let nodes = bvh::build(&mut prims);
        let clusters = bvh::clusters(&nodes, prims.len(), CLUSTER);
        let mut slots = vec![0u32; prims.len()];
        for (slot, p) in prims.iter().enumerate() {
            slots[(p.id - first_id) as usize] = slot as u32;
        }
        Scene {
            frame,
            prims,
            nodes,
            clusters,
            first_id,
            slots,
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

    /// Bytes held by the spheres, the tree and its clusters.
    pub fn memory_bytes(&self) -> usize {
        self.prims.capacity() * std::mem::size_of::<Prim>()
            + self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.clusters.capacity() * std::mem::size_of::<Cluster>()
            + self.slots.capacity() * 4
    }

    /// Centre (relative to the frame centre) and radius of particle `id`
    /// (an id hits carry), if the scene holds it.
    pub(crate) fn sphere_of(&self, id: u32) -> Option<&Prim> {
        let i = id.checked_sub(self.first_id)? as usize;
        Some(&self.prims[*self.slots.get(i)? as usize])
    }

    /// Whether the ray `o + t·d` (`d` unit) meets a sphere other than
    /// particle `skip` at some `0 < t ≤ tmax`: an any-hit query, which
    /// stops at the first sphere found (occlusion needs no nearest hit).
    ///
    /// The sphere in slot `hint` is tried first (the last occluder of rays
    /// from the same point, which often blocks the next one too), and the
    /// occluder found is left there (`u32::MAX`: none yet).
    pub(crate) fn occluded(
        &self,
        o: [f32; 3],
        d: [f32; 3],
        tmax: f32,
        skip: u32,
        hint: &mut u32,
    ) -> bool {
        if let Some(p) = self.prims.get(*hint as usize) {
            if p.id != skip && ray_sphere(o, d, p).is_some_and(|t| t <= tmax) {
                return true;
            }
        }
        if self.nodes.is_empty() {
            return false;
        }
        let inv = d.map(|v| 1.0 / v);
        if box_entry(&self.nodes[0], o, inv, tmax).is_none() {
            return false;
        }
        // Nodes whose boxes the ray enters; the nearer child is visited
        // first, since what occludes a surface point is mostly next to it.
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let ni = stack[sp];
            let node = &self.nodes[ni as usize];
            if let Some((first, count)) = node.leaf() {
                let hit = self.prims[first..first + count]
                    .iter()
                    .position(|p| p.id != skip && ray_sphere(o, d, p).is_some_and(|t| t <= tmax));
                if let Some(k) = hit {
                    *hint = (first + k) as u32;
                    return true;
                }
                continue;
            }
            let (left, right) = (ni + 1, ni + node.a);
            let tl = box_entry(&self.nodes[left as usize], o, inv, tmax);
            let tr = box_entry(&self.nodes[right as usize], o, inv, tmax);
            match (tl, tr) {
                (Some(a), Some(b)) => {
                    let (near, far) = if a <= b { (left, right) } else { (right, left) };
                    stack[sp] = far;
                    stack[sp + 1] = near;
                    sp += 2;
                }
                (Some(_), None) => {
                    stack[sp] = left;
                    sp += 1;
                }
                (None, Some(_)) => {
                    stack[sp] = right;
                    sp += 1;
                }
                (None, None) => {}
            }
        }
        false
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
        let enter = |n: &Node, tmax: f32| box_entry(n, o, inv, tmax);
        let mut best: Option<(f32, usize)> = None;
        let mut best_t = f32::INFINITY;
        // Deferred far children with their entry distances.
        let mut stack = [(0u32, 0.0f32); 64];
        let mut sp = 0;
        let mut cur = enter(&self.nodes[0], best_t).map(|_| 0u32);
        loop {
            let Some(ni) = cur else {
                // Pop the next deferred node that can still beat the best hit.
                cur = None;
                while sp > 0 {
                    sp -= 1;
                    if stack[sp].1 <= best_t {
                        cur = Some(stack[sp].0);
                        break;
                    }
                }
                if cur.is_none() {
                    break;
                }
                continue;
            };
            let node = &self.nodes[ni as usize];
            if let Some((first, count)) = node.leaf() {
                for (slot, p) in self.prims[first..first + count].iter().enumerate() {
                    let Some(t) = ray_sphere(o, d, p) else {
                        continue;
                    };
                    if t < best_t
                        || (t == best_t && best.is_some_and(|(_, s)| p.id < self.prims[s].id))
                    {
                        best_t = t;
                        best = Some((t, first + slot));
                    }
                }
                cur = None;
            } else {
                let (left, right) = (ni + 1, ni + node.a);
                let tl = enter(&self.nodes[left as usize], best_t);
                let tr = enter(&self.nodes[right as usize], best_t);
                cur = match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far, tfar) = if a <= b {
                            (left, right, b)
                        } else {
                            (right, left, a)
                        };
                        stack[sp] = (far, tfar);
                        sp += 1;
                        Some(near)
                    }
                    (Some(_), None) => Some(left),
                    (None, Some(_)) => Some(right),
                    (None, None) => None,
                };
            }
        }
        best
    }

    /// The first hit of one ray, with normals; `basis` is the camera's.
    pub fn trace_ray(&self, ray: &Ray, cam: &Camera) -> Option<Hit> {
        let (t, slot) = self.intersect(ray)?;
        let p = &self.prims[slot];
        let normal = surface_normal(ray.origin, ray.dir, t, p);
        Some(Hit {
            t,
            particle: p.id,
            normal,
            view_normal: cam.basis().to_view(normal),
        })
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
}
