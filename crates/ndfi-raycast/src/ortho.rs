//! Whole-view z-buffer splatter for orthographic cameras. Per view, the
//! scene's clusters (small subtrees of the tree, see `bvh::clusters`) are
//! projected once and bucketed by the bands of sample rows they may touch.
//! A band then takes its clusters nearest-first and rasterises their spheres'
//! exact discs over its sample rows into a z-buffer of packed `(depth key,
//! particle id)` words: the minimum is the nearest surface point, equal
//! depths going to the lower particle id, whatever order the spheres arrive
//! in. A cluster or sphere whose nearest possible key lies behind every
//! sample of the column blocks it spans is skipped, which is what makes
//! dense scenes cheap. Hits are made from each sample's winner with DESIGN
//! §3's normal.
//!
//! Memory per view: the sample coordinates, a few words per cluster and per
//! (cluster, band) pair, and one band's z-buffer per running task.

use std::ops::Range;

use ndfi_math::Vec3;
use rayon::prelude::*;

use crate::bvh::{Cluster, Prim};
use crate::camera::{Camera, OrthoCamera};
use crate::sample::sample_offset;
use crate::splat::grid_span;
use crate::trace::{Hit, Scene};

type V3 = [f32; 3];

/// Target samples in one band's z-buffer (8 bytes each: 256 KiB, in L2).
const BAND_SAMPLES: usize = 1 << 15;
/// Columns per block of the occlusion test's far words.
const BLOCK: usize = 32;

#[inline]
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Maps an f32 (not NaN) to a u32 with the same order; `-0.0` must have been
/// folded into `+0.0` so that equal keys compare equal.
#[inline]
fn order_bits(key: f32) -> u32 {
    let b = key.to_bits();
    if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

#[inline]
fn from_order_bits(o: u32) -> f32 {
    f32::from_bits(if o >> 31 == 1 { o & 0x7fff_ffff } else { !o })
}

/// Largest key of column block `blk` over all rows of `key` (`cols` a row),
/// `INFINITY` as soon as a row has an empty sample there. Lane-wise maxima so
/// it vectorises; keys are never NaN.
fn block_far(key: &[f32], cols: usize, blk: usize) -> f32 {
    let (b0, b1) = (blk * BLOCK, ((blk + 1) * BLOCK).min(cols));
    let mut m = [f32::NEG_INFINITY; 8];
    for row in key.chunks_exact(cols) {
        let mut lanes = row[b0..b1].chunks_exact(8);
        for c in &mut lanes {
            for (m, &k) in m.iter_mut().zip(c) {
                *m = if k > *m { k } else { *m };
            }
        }
        for (m, &k) in m.iter_mut().zip(lanes.remainder()) {
            *m = if k > *m { k } else { *m };
        }
        if m.contains(&f32::INFINITY) {
            return f32::INFINITY;
        }
    }
    m.into_iter().fold(f32::NEG_INFINITY, f32::max)
}

/// Per-task buffers of [`OrthoView::rasterise`].
#[derive(Default)]
struct Scratch {
    /// Nearest key of each sample (`INFINITY`: none yet) and its particle id.
    key: Vec<f32>,
    id: Vec<u32>,
    /// Largest key of each column block of the band.
    far: Vec<f32>,
    /// The band's clusters as (near word | index, columns), sorted.
    order: Vec<(u64, (u32, u32))>,
}

/// Where a cluster may appear in this view.
#[derive(Clone, Copy)]
struct Footprint {
    /// Order bits of its nearest possible key (see [`order_bits`]).
    near: u32,
    cols: (u32, u32),
}

/// One orthographic view prepared for sampling: sample coordinates and the
/// clusters bucketed by band. Covers pixel rows `rows` only.
pub(crate) struct OrthoView<'a> {
    scene: &'a Scene,
    cam: OrthoCamera,
    s: usize,
    rows: Range<u32>,
    /// Plane `u` of every sample column, `v` of every sample row of `rows`.
    xs: Vec<f32>,
    ys: Vec<f32>,
    inv_dx: f32,
    inv_dy: f32,
    /// Sample rows per band (whole pixel rows).
    band_rows: usize,
    basis: [V3; 3],
    /// Subtracted from every nearest-possible key, for rounding.
    margin: f32,
    /// Per cluster, `None` outside the window.
    footprints: Vec<Option<Footprint>>,
    /// Clusters of band `b`: `band_clusters[band_start[b]..band_start[b + 1]]`.
    band_clusters: Vec<u32>,
    band_start: Vec<u32>,
}

impl<'a> OrthoView<'a> {
    pub(crate) fn new(
        scene: &'a Scene,
        cam: &Camera,
        c: &OrthoCamera,
        s: u32,
        rows: Range<u32>,
    ) -> Self {
        let su = s as usize;
        // Sample positions through the camera's one mapping, as the ray path takes them.
        let xs: Vec<f32> = (0..c.width * s)
            .map(|col| {
                let px = (col / s) as f64 + sample_offset(s, col % s).0;
                cam.plane_xy(px, 0.0).0 as f32
            })
            .collect();
        let ys: Vec<f32> = (rows.start * s..rows.end * s)
            .map(|row| {
                let py = (row / s) as f64 + sample_offset(s, (row % s) * s).1;
                cam.plane_xy(0.0, py).1 as f32
            })
            .collect();
        // Grid steps for the conservative index ranges (the exact test decides).
        let step = |a: &[f32]| match a {
            [first, .., last] => {
                ((*first - *last).abs() / (a.len() - 1) as f32).max(f32::MIN_POSITIVE)
            }
            _ => 1.0,
        };
        let (inv_dx, inv_dy) = (1.0 / step(&xs), 1.0 / step(&ys));
        let band_rows = su * (BAND_SAMPLES / xs.len().max(1) / su).max(1);
        let f32v = |v: Vec3| [v.x as f32, v.y as f32, v.z as f32];
        let b = c.basis;
        let mut view = OrthoView {
            scene,
            cam: *c,
            s: su,
            rows,
            xs,
            ys,
            inv_dx,
            inv_dy,
            band_rows,
            basis: [f32v(b.right), f32v(b.up), f32v(b.omega)],
            // Keys are within about R of 0: this is many ulps of R.
            margin: scene.frame().radius as f32 * 1e-5,
            footprints: Vec::new(),
            band_clusters: Vec::new(),
            band_start: Vec::new(),
        };
        if !view.xs.is_empty() && !view.ys.is_empty() {
            view.bucket();
        }
        view
    }

    /// Projects every cluster's box and counting-sorts the clusters by band.
    fn bucket(&mut self) {
        let nbands = self.ys.len().div_ceil(self.band_rows);
        let this = &*self;
        let spans: Vec<Option<(Footprint, (usize, usize))>> = this
            .scene
            .clusters
            .par_iter()
            .map(|cl| this.cluster_span(cl))
            .collect();
        let mut start = vec![0u32; nbands + 1];
        for (_, (b0, b1)) in spans.iter().flatten() {
            for c in &mut start[b0 + 1..=b1 + 1] {
                *c += 1;
            }
        }
        for b in 0..nbands {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; start[nbands] as usize];
        for (i, (_, (b0, b1))) in spans
            .iter()
            .enumerate()
            .filter_map(|(i, s)| Some((i, s.as_ref()?)))
        {
            for f in &mut fill[*b0..=*b1] {
                list[*f as usize] = i as u32;
                *f += 1;
            }
        }
        self.footprints = spans.iter().map(|s| s.map(|s| s.0)).collect();
        self.band_clusters = list;
        self.band_start = start;
    }

    /// Footprint and band range of a cluster's box (exact projection of the
    /// box: centre ± extent along each view axis).
    fn cluster_span(&self, cl: &Cluster) -> Option<(Footprint, (usize, usize))> {
        let c = [0, 1, 2].map(|k| 0.5 * (cl.lo[k] + cl.hi[k]));
        let e = [0, 1, 2].map(|k| 0.5 * (cl.hi[k] - cl.lo[k]));
        let abs = |v: V3| v.map(f32::abs);
        let [r, u, w] = self.basis;
        let (cu, eu) = (dot(c, r), dot(e, abs(r)) + self.margin);
        let (cv, ev) = (dot(c, u), dot(e, abs(u)) + self.margin);
        let near = -(dot(c, w) + dot(e, abs(w))) - self.margin;
        let (x0, y0) = (self.xs[0], self.ys[0]);
        let cols = grid_span(cu - eu, cu + eu, x0, self.inv_dx, self.xs.len())?;
        let rows = grid_span(
            y0 - (cv + ev),
            y0 - (cv - ev),
            0.0,
            self.inv_dy,
            self.ys.len(),
        )?;
        (cols.0 <= cols.1 && rows.0 <= rows.1).then_some((
            Footprint {
                near: order_bits(near + 0.0),
                cols: (cols.0 as u32, cols.1 as u32),
            },
            (rows.0 / self.band_rows, rows.1 / self.band_rows),
        ))
    }

    /// Pixel rows per band: callers splitting the view across threads do
    /// best with multiples of it.
    pub(crate) fn band_pixels(&self) -> u32 {
        (self.band_rows / self.s) as u32
    }

    /// `(u, v, ω-depth)` of a sphere centre.
    #[inline]
    fn project(&self, p: &Prim) -> V3 {
        let [r, u, w] = self.basis;
        [dot(p.c, r), dot(p.c, u), dot(p.c, w)]
    }

    /// Sample rows (of this view's rows) and columns the disc of `p` may
    /// touch, with one sample of slack.
    #[inline]
    fn span(&self, p: &Prim, at: V3) -> Option<((usize, usize), (usize, usize))> {
        let (x0, y0) = (self.xs[0], self.ys[0]);
        let cols = grid_span(at[0] - p.r, at[0] + p.r, x0, self.inv_dx, self.xs.len())?;
        let rows = grid_span(
            y0 - (at[1] + p.r),
            y0 - (at[1] - p.r),
            0.0,
            self.inv_dy,
            self.ys.len(),
        )?;
        (cols.0 <= cols.1 && rows.0 <= rows.1).then_some((rows, cols))
    }

    /// Nearest key and its particle id of every sample of band-local rows
    /// `r0..r1` (row-major in `scratch`, cleared here).
    fn rasterise(&self, band: usize, r0: usize, r1: usize, scratch: &mut Scratch) {
        let cols = self.xs.len();
        let Scratch {
            key,
            id,
            far,
            order,
        } = scratch;
        let n = (r1 - r0) * cols;
        key.clear();
        key.resize(n, f32::INFINITY);
        id.clear();
        id.resize(n, u32::MAX);
        far.clear();
        far.resize(cols.div_ceil(BLOCK), f32::INFINITY);
        // Nearest first, ties by cluster index: the far keys then fall early.
        order.clear();
        order.extend(
            self.band_clusters[self.band_start[band] as usize..self.band_start[band + 1] as usize]
                .iter()
                .map(|&ci| {
                    let f = self.footprints[ci as usize].expect("bucketed clusters are visible");
                    ((f.near as u64) << 32 | ci as u64, f.cols)
                }),
        );
        order.sort_unstable_by_key(|o| o.0);
        // Behind every sample of columns `c0..=c1`: cannot win any of them
        // (an equal key still may, on the id).
        let hidden = |far: &[f32], near: f32, (c0, c1): (usize, usize)| {
            far[c0 / BLOCK..=c1 / BLOCK].iter().all(|&f| near > f)
        };
        let x0 = self.xs[0];
        for &(word, (c0, c1)) in order.iter() {
            let near = from_order_bits((word >> 32) as u32);
            if hidden(far, near, (c0 as usize, c1 as usize)) {
                continue;
            }
            let cl = &self.scene.clusters[(word & 0xffff_ffff) as usize];
            let (mut t0, mut t1) = (usize::MAX, 0);
            for p in &self.scene.prims[cl.first as usize..cl.end as usize] {
                let at = self.project(p);
                let Some(((a, z), cs)) = self.span(p, at) else {
                    continue;
                };
                let (a, z) = (a.max(r0), z.min(r1 - 1));
                if a > z || hidden(far, -(at[2] + p.r) - self.margin, cs) {
                    continue;
                }
                (t0, t1) = (t0.min(cs.0), t1.max(cs.1));
                let r2 = p.r * p.r;
                let pid = p.id;
                // Small discs test their whole box; wide ones each row's
                // exact chord (one sample of slack), skipping the rest.
                let small = cs.1 - cs.0 < 8;
                for row in a..=z {
                    let dy = self.ys[row] - at[1];
                    let (c0, c1) = if small {
                        cs
                    } else {
                        let h2 = r2 - dy * dy;
                        if h2 < 0.0 {
                            continue;
                        }
                        let hw = h2.sqrt();
                        match grid_span(at[0] - hw, at[0] + hw, x0, self.inv_dx, cols) {
                            Some(c) => c,
                            None => continue,
                        }
                    };
                    let at_row = (row - r0) * cols;
                    let krow = &mut key[at_row + c0..=at_row + c1];
                    let irow = &mut id[at_row + c0..=at_row + c1];
                    // Branch-free so the span vectorises; the select drops
                    // the NaN of a sample outside the disc.
                    for ((k, i), &x) in krow.iter_mut().zip(irow).zip(&self.xs[c0..=c1]) {
                        let dx = x - at[0];
                        let d2 = dx * dx + dy * dy;
                        // Key: −(ω-depth of the surface point).
                        let z = -(at[2] + (r2 - d2).sqrt());
                        let z = if d2 < r2 { z } else { f32::INFINITY };
                        // Outside the disc `z` is infinite: it may take the
                        // id of a still-empty sample, which stays a miss.
                        let wins = (z < *k) | ((z == *k) & (pid < *i));
                        *k = if wins { z } else { *k };
                        *i = if wins { pid } else { *i };
                    }
                }
            }
            // Refresh the far keys of the blocks the cluster may have lowered.
            if t0 <= t1 {
                for (blk, f) in far
                    .iter_mut()
                    .enumerate()
                    .take(t1 / BLOCK + 1)
                    .skip(t0 / BLOCK)
                {
                    *f = block_far(key, cols, blk);
                }
            }
        }
    }

    /// The hit of sample (`col`, view-local `row`) from its z-buffer entry.
    #[inline]
    fn hit(&self, key: f32, id: u32, col: usize, row: usize) -> Option<Hit> {
        if key == f32::INFINITY {
            return None;
        }
        let p = &self.scene.prims[self.scene.slot_of[id as usize] as usize];
        let [r, u, _] = self.basis;
        // DESIGN §3: n = (d_x/r, d_y/r, sqrt(1 − |d|²/r²)).
        let (dx, dy) = (
            (self.xs[col] - dot(p.c, r)) / p.r,
            (self.ys[row] - dot(p.c, u)) / p.r,
        );
        let nz = (1.0 - dx * dx - dy * dy).max(0.0).sqrt();
        let view_normal = Vec3::new(dx as f64, dy as f64, nz as f64);
        Some(Hit {
            t: self.cam.frame.radius as f32 + key,
            particle: p.id,
            // Unit to f32 rounding already: no renormalisation.
            normal: self.cam.basis.to_world(view_normal),
            view_normal,
        })
    }

    /// [`Scene::trace_rows`] for pixel rows `rows` (within this view's rows).
    pub(crate) fn trace_rows(
        &self,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[Option<Hit>]),
    ) {
        let s = self.s;
        let w = self.cam.width as usize;
        let cols = self.xs.len();
        let mut hits = vec![None; s * s];
        let mut scratch = Scratch::default();
        let local = |y: u32| (y - self.rows.start) as usize * s;
        let (mut r0, end) = (local(rows.start), local(rows.end));
        while r0 < end {
            let band = r0 / self.band_rows;
            let r1 = ((band + 1) * self.band_rows).min(end);
            if self.band_start.is_empty() {
                scratch.key.clear();
                scratch.key.resize((r1 - r0) * cols, f32::INFINITY);
                scratch.id.clear();
                scratch.id.resize((r1 - r0) * cols, u32::MAX);
            } else {
                self.rasterise(band, r0, r1, &mut scratch);
            }
            for py in (r0..r1).step_by(s) {
                for x in 0..w {
                    for (k, h) in hits.iter_mut().enumerate() {
                        let (row, col) = (py + k / s, x * s + k % s);
                        let at = (row - r0) * cols + col;
                        *h = self.hit(scratch.key[at], scratch.id[at], col, row);
                    }
                    sink(x as u32, self.rows.start + (py / s) as u32, &hits);
                }
            }
            r0 = r1;
        }
    }
}
