//! Whole-view z-buffer splatter for orthographic cameras. Per view, the
//! scene's clusters (small subtrees of the tree, see `bvh::clusters`) are
//! projected once and bucketed by the bands of sample rows they may touch.
//! A band then takes its clusters nearest-first, projects each one's spheres
//! eight at a time (spans and nearest keys, see `OrthoView::stage`) and
//! rasterises their exact discs over its sample rows into a z-buffer of
//! depth keys with the winner's slot (8 bytes a sample): the least key is
//! the nearest surface point, equal keys going to the lower particle id
//! (looked up in the rare case of a tie), whatever order the spheres arrive
//! in. The depth test runs on aligned 8-sample windows (AVX2 where the CPU
//! has it, else two SSE2 quads; the same bits either way; `simd.rs` holds
//! it with the z-buffer, and all of the splatter's `unsafe`). A cluster or
//! sphere whose nearest possible key lies behind every sample of the
//! occlusion tiles (8 columns × 4 rows) it spans is skipped, which is what
//! makes dense scenes cheap. Hits are made from each sample's winner with
//! docs/design.md §3's normal.
//!
//! Memory per view: the sample coordinates, a few words per cluster and per
//! (cluster, band) pair, and one band's z-buffer (and one cluster's
//! projections, about 2.3 KiB) per running task.

mod simd;

use std::ops::Range;

use ndfi_math::cpu::{prefetch, Avx2};
use ndfi_math::Vec3;
use rayon::prelude::*;

use crate::bvh::{order_bits, Cluster, Prim};
use crate::camera::{Camera, OrthoCamera};
use crate::geom::{dot, f32v, grid_cells, grid_span, V3};
use crate::sample::Strata;
use crate::scene::{Depth, Hit, Scene, CLUSTER};
use simd::{Band, Disc, ZBuffer, LANES};

/// Target samples in one band's z-buffer (8 bytes each, key and slot:
/// 512 KiB, in L2; taller bands re-project fewer of the clusters that
/// straddle two).
const BAND_SAMPLES: usize = 1 << 16;
/// Sample rows per tile of the occlusion test's far keys; a tile's columns
/// are one aligned [`LANES`] window. Small tiles matter: one empty sample
/// (a pinhole between particles) makes its whole tile's far key infinite.
const TILE_ROWS: usize = 4;

/// The inverse of [`order_bits`].
#[inline(always)]
fn from_order_bits(o: u32) -> f32 {
    f32::from_bits(if o >> 31 == 1 { o & 0x7fff_ffff } else { !o })
}

/// Largest key of tile (`tr`, `tc`) of a z-buffer of `rows` rows (`stride`
/// a row), `INFINITY` as soon as one of its samples is still empty (the
/// common case of sparse views, hence the early exit). The padding columns
/// hold `-INFINITY` keys, which never count. Keys are never NaN. Inlined
/// into the rasteriser: a call per refreshed tile showed in counts.
#[inline(always)]
fn tile_far(key: &[f32], stride: usize, rows: usize, tr: usize, tc: usize) -> f32 {
    let mut m = [f32::NEG_INFINITY; LANES];
    for row in tr * TILE_ROWS..((tr + 1) * TILE_ROWS).min(rows) {
        let at = row * stride + tc * LANES;
        for (m, &k) in m.iter_mut().zip(&key[at..at + LANES]) {
            *m = if k > *m { k } else { *m };
        }
        if m.contains(&f32::INFINITY) {
            return f32::INFINITY;
        }
    }
    m.into_iter().fold(f32::NEG_INFINITY, f32::max)
}

/// Whether a key `near` lies behind every sample of the occlusion tiles
/// (row-major far keys, `tcols` a row) over columns `c0..=c1` and band-local
/// rows `ra..=rz`, so that it cannot win any of them (an equal key still
/// may, on the id). Spans of at most 2 × 2 tiles (most spheres) take four
/// loads and no data-dependent branch; far keys are never NaN, so plain
/// compares serve as `max`.
#[inline(always)]
fn hidden(
    far: &[f32],
    tcols: usize,
    near: f32,
    (c0, c1): (usize, usize),
    (ra, rz): (usize, usize),
) -> bool {
    let max = |a: f32, b: f32| if a > b { a } else { b };
    let (ta, tz, tc0, tc1) = (ra / TILE_ROWS, rz / TILE_ROWS, c0 / LANES, c1 / LANES);
    if tz - ta <= 1 && tc1 - tc0 <= 1 {
        let (a, z) = (ta * tcols, tz * tcols);
        let m = max(
            max(far[a + tc0], far[a + tc1]),
            max(far[z + tc0], far[z + tc1]),
        );
        return near > m;
    }
    for tr in ta..tz + 1 {
        for &f in &far[tr * tcols + tc0..tr * tcols + tc1 + 1] {
            if near <= f {
                return false;
            }
        }
    }
    true
}

/// How many pixels ahead the sampler prefetches the winners' spheres.
const PREFETCH_PIXELS: usize = 3;

/// Per-task buffers of [`OrthoView::rasterise`].
#[derive(Default)]
struct Scratch {
    zbuf: ZBuffer,
    /// Largest key of each tile of the band (see [`tile_far`]), row-major.
    far: Vec<f32>,
}

/// A cluster's spheres projected for one band (see [`OrthoView::stage`]),
/// one array per quantity.
struct Staged {
    /// `(u, v, ω-depth)` of each centre.
    at: [[f32; CLUSTER]; 3],
    r: [f32; CLUSTER],
    /// First and last sample row (of the view's) and column the disc may touch.
    rows: [[i32; CLUSTER]; 2],
    cols: [[i32; CLUSTER]; 2],
    /// Nearest possible key, less the rounding margin.
    near: [f32; CLUSTER],
    live: u64,
}

// `live` has a bit per sphere of a cluster.
const _: () = assert!(CLUSTER <= 64);

/// Where a cluster may appear in this view.
#[derive(Clone, Copy)]
struct Footprint {
    /// Order bits of its nearest possible key (see [`order_bits`]).
    near: u32,
    cols: (u32, u32),
    /// Sample rows of the view (not band-local).
    rows: (u32, u32),
}

/// One orthographic view prepared for sampling: sample coordinates and the
/// clusters bucketed by band. Covers pixel rows `rows` only.
pub(crate) struct OrthoView<'a> {
    scene: &'a Scene,
    cam: OrthoCamera,
    s: usize,
    rows: Range<u32>,
    /// Sample columns.
    cols: usize,
    /// Plane `u` of every sample column (then [`LANES`] infinite padding
    /// ones, which no disc covers), `v` of every sample row of `rows`.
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
    /// Clusters of band `b`, nearest first (ties by index):
    /// `band_clusters[band_start[b]..band_start[b + 1]]`.
    band_clusters: Vec<u32>,
    band_start: Vec<u32>,
}

impl<'a> OrthoView<'a> {
    pub(crate) fn new(
        scene: &'a Scene,
        cam: &Camera,
        c: &OrthoCamera,
        strata: Strata,
        rows: Range<u32>,
    ) -> Self {
        let s = strata.per_side();
        let su = s as usize;
        // Sample positions through the camera's one mapping, as the ray path takes them.
        let xs: Vec<f32> = (0..c.width * s)
            .map(|col| {
                let px = (col / s) as f64 + strata.offset(col % s);
                cam.plane_xy(px, 0.0).0 as f32
            })
            .collect();
        let ys: Vec<f32> = (rows.start * s..rows.end * s)
            .map(|row| {
                let py = (row / s) as f64 + strata.offset(row % s);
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
        let cols = xs.len();
        // Whole pairs of pixel rows: the bake makes each band's next mip
        // level from it.
        let band_rows = 2 * su * (BAND_SAMPLES / cols.max(1) / (2 * su)).max(1);
        let mut xs = xs;
        xs.resize((cols + LANES).next_multiple_of(LANES), f32::INFINITY);
        let b = c.basis;
        let mut view = OrthoView {
            scene,
            cam: *c,
            s: su,
            rows,
            cols,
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
        if cols > 0 && !view.ys.is_empty() {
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
        // Nearest first, ties by cluster index, once for the whole view:
        // every band's list then comes out in that order (the far keys fall
        // early), with no sort per band.
        let mut order: Vec<u64> = spans
            .iter()
            .enumerate()
            .filter_map(|(i, s)| Some((s.as_ref()?.0.near as u64) << 32 | i as u64))
            .collect();
        order.sort_unstable();
        let mut fill = start.clone();
        let mut list = vec![0u32; start[nbands] as usize];
        for word in order {
            let i = (word & 0xffff_ffff) as usize;
            let (_, (b0, b1)) = spans[i].expect("visible");
            for f in &mut fill[b0..=b1] {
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
        let cols = grid_span(cu - eu, cu + eu, x0, self.inv_dx, self.cols)?;
        let rows = grid_span(
            y0 - (cv + ev),
            y0 - (cv - ev),
            0.0,
            self.inv_dy,
            self.ys.len(),
        )?;
        (cols.0 <= cols.1 && rows.0 <= rows.1).then_some((
            Footprint {
                // `+ 0.0` folds `-0.0`, so that equal keys compare equal.
                near: order_bits(near + 0.0),
                cols: (cols.0 as u32, cols.1 as u32),
                rows: (rows.0 as u32, rows.1 as u32),
            },
            (rows.0 / self.band_rows, rows.1 / self.band_rows),
        ))
    }

    /// Z-buffer row length: the view's columns and at least [`LANES`]
    /// padding ones, a whole number of aligned 8-lane windows.
    fn stride(&self) -> usize {
        (self.cols + LANES).next_multiple_of(LANES)
    }

    /// Pixel rows per band: callers splitting the view across threads do
    /// best with multiples of it.
    pub(crate) fn band_pixels(&self) -> u32 {
        (self.band_rows / self.s) as u32
    }

    /// Nearest key and its winner's slot of every sample of band-local rows
    /// `r0..r1` (row-major in `scratch`, cleared here). Where the CPU has
    /// AVX2 the same code runs with 8-lane small-disc tests: the same
    /// IEEE operations per lane, so the same bits.
    fn rasterise(&self, band: usize, r0: usize, r1: usize, scratch: &mut Scratch) {
        match Avx2::detect() {
            Some(avx2) => self.rasterise_avx2(avx2, band, r0, r1, scratch),
            None => self.rasterise_with::<true>(None, band, r0, r1, scratch),
        }
    }

    /// [`Self::rasterise`] compiled for AVX2, with its 8-lane depth test.
    fn rasterise_avx2(&self, avx2: Avx2, band: usize, r0: usize, r1: usize, scratch: &mut Scratch) {
        avx2.run(|| self.rasterise_with::<true>(Some(avx2), band, r0, r1, scratch))
    }

    /// `avx2`: use the 8-lane depth test (a constant where this is inlined);
    /// `CULL = false` skips the occlusion tests (for the test that culling
    /// changes nothing).
    #[inline(always)]
    fn rasterise_with<const CULL: bool>(
        &self,
        avx2: Option<Avx2>,
        band: usize,
        r0: usize,
        r1: usize,
        scratch: &mut Scratch,
    ) {
        let (cols, stride) = (self.cols, self.stride());
        let Scratch { zbuf, far } = scratch;
        zbuf.clear(r1 - r0, stride, self.cols);
        let prims = &self.scene.prims[..];
        let mut zb = Band::new(zbuf, &self.xs, &self.ys[r0..r1], prims);
        let rows = r1 - r0;
        let tcols = stride / LANES;
        far.clear();
        far.resize(rows.div_ceil(TILE_ROWS) * tcols, f32::INFINITY);
        let x0 = self.xs[0];
        let band_list =
            &self.band_clusters[self.band_start[band] as usize..self.band_start[band + 1] as usize];
        // Every lane a cluster uses is written before it is read.
        let mut st = Staged {
            at: [[0.0; CLUSTER]; 3],
            r: [0.0; CLUSTER],
            rows: [[0; CLUSTER]; 2],
            cols: [[0; CLUSTER]; 2],
            near: [0.0; CLUSTER],
            live: 0,
        };
        for &ci in band_list {
            let ci = ci as usize;
            let f = self.footprints[ci].expect("bucketed clusters are visible");
            let near = from_order_bits(f.near);
            // Callers may start mid-band: a bucketed cluster can miss `r0..r1`.
            let (fa, fz) = (f.rows.0 as usize, f.rows.1 as usize);
            if fz < r0 || fa >= r1 {
                continue;
            }
            let fcols = (f.cols.0 as usize, f.cols.1 as usize);
            if CULL
                && hidden(
                    far,
                    tcols,
                    near,
                    fcols,
                    (fa.max(r0) - r0, fz.min(r1 - 1) - r0),
                )
            {
                continue;
            }
            let cl = &self.scene.clusters[ci];
            // Columns and band-local rows the cluster's discs may have lowered.
            let (mut t0, mut t1) = (usize::MAX, 0);
            let (mut ta, mut tz) = (usize::MAX, 0);
            let first = cl.first as usize;
            let members = &prims[first..cl.end as usize];
            self.stage(members, r0, r1, &mut st);
            let mut live = st.live;
            while live != 0 {
                let j = live.trailing_zeros() as usize;
                live &= live - 1;
                let (a, z) = (st.rows[0][j] as usize, st.rows[1][j] as usize);
                let cs = (st.cols[0][j] as usize, st.cols[1][j] as usize);
                if CULL && hidden(far, tcols, st.near[j], cs, (a - r0, z - r0)) {
                    continue;
                }
                (t0, t1) = (t0.min(cs.0), t1.max(cs.1));
                (ta, tz) = (ta.min(a - r0), tz.max(z - r0));
                let r = st.r[j];
                let d = Disc {
                    at: [st.at[0][j], st.at[1][j], st.at[2][j]],
                    r2: r * r,
                    pid: members[j].id,
                    me: (first + j) as u32,
                };
                let at = d.at;
                if cs.1 - cs.0 < LANES {
                    zb.test_small(avx2, d, (a - r0, z - r0), cs);
                    continue;
                }
                // Wide discs: each row's exact chord (one sample of slack),
                // in whole quads from an aligned column (the padding takes
                // the overhang). Outside the disc `z` is infinite: it may
                // take the id of a still-empty sample, which stays a miss.
                for row in a..=z {
                    let dy = self.ys[row] - at[1];
                    // Exact: then every sample's `d2 ≥ dy² ≥ r2`.
                    if dy * dy >= d.r2 {
                        continue;
                    }
                    let hw = (d.r2 - dy * dy).sqrt();
                    let Some((c0, c1)) = grid_span(at[0] - hw, at[0] + hw, x0, self.inv_dx, cols)
                    else {
                        continue;
                    };
                    zb.test_span(d, dy, row - r0, (c0, c1));
                }
            }
            // Refresh the far keys of the tiles the cluster may have lowered
            // (only samples inside a disc, which its spans cover, can be).
            if t0 <= t1 {
                for tr in ta / TILE_ROWS..tz / TILE_ROWS + 1 {
                    for tc in t0 / LANES..t1 / LANES + 1 {
                        far[tr * tcols + tc] = tile_far(zb.key(), stride, rows, tr, tc);
                    }
                }
            }
        }
    }

    /// The spheres of one cluster as the view's sample rows `r0..r1` see
    /// them, projected [`LANES`] at a time in plain lane loops, which
    /// vectorise (per sphere, scalar projection and span tests were most of
    /// a sparse view's rasterisation): `dot`'s operations and [`grid_cells`]
    /// lane for lane, so the same spans. Bit `j` of `live`: sphere `j`'s
    /// spans are not empty.
    #[inline(always)]
    fn stage(&self, members: &[Prim], r0: usize, r1: usize, st: &mut Staged) {
        st.live = 0;
        let [bu, bv, bw] = self.basis;
        let (x0, y0) = (self.xs[0], self.ys[0]);
        let (lo_row, hi_row) = (r0 as i32, (r1 - 1) as i32);
        for (k, chunk) in members.chunks(LANES).enumerate() {
            // Missing lanes are NaN: every test below fails for them.
            let mut c = [[f32::NAN; LANES]; 4];
            for (l, p) in chunk.iter().enumerate() {
                (c[0][l], c[1][l], c[2][l], c[3][l]) = (p.c[0], p.c[1], p.c[2], p.r);
            }
            let [x, y, z, r] = c;
            let o = k * LANES;
            let (mut u, mut v, mut w, mut near) =
                ([0.0f32; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
            let (mut ra, mut za, mut c0, mut c1) =
                ([0i32; LANES], [0; LANES], [0; LANES], [0; LANES]);
            let mut ok = [false; LANES];
            for l in 0..LANES {
                u[l] = x[l] * bu[0] + y[l] * bu[1] + z[l] * bu[2];
                v[l] = x[l] * bv[0] + y[l] * bv[1] + z[l] * bv[2];
                w[l] = x[l] * bw[0] + y[l] * bw[1] + z[l] * bw[2];
            }
            for l in 0..LANES {
                let (first, last, rows_meet) = grid_cells(
                    y0 - (v[l] + r[l]),
                    y0 - (v[l] - r[l]),
                    0.0,
                    self.inv_dy,
                    self.ys.len(),
                );
                let cols_meet;
                (c0[l], c1[l], cols_meet) =
                    grid_cells(u[l] - r[l], u[l] + r[l], x0, self.inv_dx, self.cols);
                (ra[l], za[l]) = (first.max(lo_row), last.min(hi_row));
                ok[l] = rows_meet & cols_meet & (ra[l] <= za[l]) & (c0[l] <= c1[l]);
                near[l] = -(w[l] + r[l]) - self.margin;
            }
            let span = o..o + LANES;
            st.at[0][span.clone()].copy_from_slice(&u);
            st.at[1][span.clone()].copy_from_slice(&v);
            st.at[2][span.clone()].copy_from_slice(&w);
            st.r[span.clone()].copy_from_slice(&r);
            st.rows[0][span.clone()].copy_from_slice(&ra);
            st.rows[1][span.clone()].copy_from_slice(&za);
            st.cols[0][span.clone()].copy_from_slice(&c0);
            st.cols[1][span.clone()].copy_from_slice(&c1);
            st.near[span.clone()].copy_from_slice(&near);
            let bits = ok
                .iter()
                .enumerate()
                .fold(0u64, |m, (l, &b)| m | (b as u64) << l);
            st.live |= bits << o;
        }
    }

    /// `(u, v, r)` of sphere `p`: its centre on the view plane and radius.
    #[inline(always)]
    fn plane_disc(&self, p: &Prim) -> [f32; 3] {
        let [r, u, _] = self.basis;
        [dot(p.c, r), dot(p.c, u), p.r]
    }

    /// docs/design.md §3's view-plane normal `(d_x/r, d_y/r)` of sample (`col`,
    /// view-local `row`) on the disc [`Self::plane_disc`] gave;
    /// `n_z = sqrt(1 − n_x² − n_y²)`.
    #[inline(always)]
    fn plane_normal(&self, [cu, cv, r]: [f32; 3], col: usize, row: usize) -> [f32; 2] {
        [(self.xs[col] - cu) / r, (self.ys[row] - cv) / r]
    }

    /// docs/design.md §3's view normal of sample (`col`, view-local `row`) on `p`:
    /// `n = (d_x/r, d_y/r, sqrt(1 − |d|²/r²))`.
    #[inline]
    fn view_normal(&self, p: &Prim, col: usize, row: usize) -> Vec3 {
        let [dx, dy] = self.plane_normal(self.plane_disc(p), col, row);
        let nz = (1.0 - dx * dx - dy * dy).max(0.0).sqrt();
        Vec3::new(dx as f64, dy as f64, nz as f64)
    }

    /// The hit of sample (`col`, view-local `row`) from its z-buffer entry.
    #[inline]
    fn hit(&self, key: f32, slot: u32, col: usize, row: usize) -> Option<Hit> {
        if key == f32::INFINITY {
            return None;
        }
        let p = &self.scene.prims[slot as usize];
        let view_normal = self.view_normal(p, col, row);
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
        self.emit_rows(
            rows,
            false,
            |v, key, slot, col, row, out| out.push(v.hit(key, slot, col, row)),
            sink,
        )
    }

    /// [`crate::Sampler::view_normals`]: the plane normals of the same
    /// winners as [`Self::trace_rows`], hits only, without the rest of each hit.
    pub(crate) fn view_normals(
        &self,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[[f32; 2]]),
    ) {
        self.plane_samples(rows, None, |n, _, _| n, sink)
    }

    /// [`Self::view_normals`] with each hit's particle index beside its
    /// normal (for consumers that also need the particle, e.g. its colour).
    pub(crate) fn view_samples(
        &self,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[[f32; 2]], &[u32]),
    ) {
        let (mut normals, mut ids) = (Vec::new(), Vec::new());
        self.plane_samples(
            rows,
            None,
            |n, slot, _| (n, self.scene.prims[slot as usize].id),
            &mut |x, y, samples: &[([f32; 2], u32)]| {
                normals.clear();
                ids.clear();
                normals.extend(samples.iter().map(|s| s.0));
                ids.extend(samples.iter().map(|s| s.1));
                sink(x, y, &normals, &ids)
            },
        )
    }

    /// [`crate::Sampler::view_depths`]: every sample's z-buffer key, winner
    /// and plane normal, misses included, of each pixel with a hit.
    pub(crate) fn view_depths(&self, rows: Range<u32>, sink: &mut impl FnMut(u32, u32, &[Depth])) {
        self.plane_samples(
            rows,
            Some(Depth::MISS),
            |normal, slot, key| Depth {
                key,
                id: self.scene.prims[slot as usize].id,
                normal,
            },
            sink,
        )
    }

    /// The hits' plane normals, each passed with its winner's slot and
    /// z-buffer key through `wrap` (which may ignore them at no cost); a
    /// miss pushes `miss`, or nothing without one. A pixel without a hit
    /// gets no samples at all.
    fn plane_samples<T: Copy>(
        &self,
        rows: Range<u32>,
        miss: Option<T>,
        wrap: impl Fn([f32; 2], u32, f32) -> T,
        sink: &mut impl FnMut(u32, u32, &[T]),
    ) {
        // Neighbouring samples mostly share a winner: its projected disc is
        // kept (the same dot products, so the same bits).
        let mut last = (u32::MAX, [0.0f32; 3]);
        self.emit_rows(
            rows,
            true,
            |v, key, slot, col, row, out| {
                if key == f32::INFINITY {
                    out.extend(miss);
                    return;
                }
                if last.0 != slot {
                    last = (slot, v.plane_disc(&v.scene.prims[slot as usize]));
                }
                out.push(wrap(v.plane_normal(last.1, col, row), slot, key));
            },
            sink,
        )
    }

    /// Rasterises the bands of pixel rows `rows` and hands each pixel's
    /// samples, pushed by `make(self, key, slot, col, view-local row, out)`
    /// from their z-buffer entries in sample order, to `sink` in row-major
    /// pixel order. `misses_silent`: `make` pushes nothing for a miss, so a
    /// pixel without hits may skip it.
    fn emit_rows<T>(
        &self,
        rows: Range<u32>,
        misses_silent: bool,
        mut make: impl FnMut(&Self, f32, u32, usize, usize, &mut Vec<T>),
        sink: &mut impl FnMut(u32, u32, &[T]),
    ) {
        let s = self.s;
        let w = self.cam.width as usize;
        let stride = self.stride();
        let mut samples = Vec::with_capacity(s * s);
        let mut scratch = Scratch::default();
        let mut col_hit: Vec<u8> = Vec::new();
        let local = |y: u32| (y - self.rows.start) as usize * s;
        let (mut r0, end) = (local(rows.start), local(rows.end));
        while r0 < end {
            let band = r0 / self.band_rows;
            let r1 = ((band + 1) * self.band_rows).min(end);
            if self.band_start.is_empty() {
                scratch.zbuf.clear(r1 - r0, stride, self.cols);
            } else {
                self.rasterise(band, r0, r1, &mut scratch);
            }
            let (key, slot) = (scratch.zbuf.key(), scratch.zbuf.slot());
            for py in (r0..r1).step_by(s) {
                let y = self.rows.start + (py / s) as u32;
                if misses_silent {
                    // Most pixels of a sparse view are empty: which sample
                    // columns of this pixel row hold a hit, in one
                    // vectorisable pass, instead of `make` per sample.
                    col_hit.clear();
                    col_hit.resize(self.cols, 0);
                    for row in py..py + s {
                        let at = (row - r0) * stride;
                        for (h, &k) in col_hit.iter_mut().zip(&key[at..at + self.cols]) {
                            *h |= (k != f32::INFINITY) as u8;
                        }
                    }
                }
                let first_row = (py - r0) * stride;
                for x in 0..w {
                    samples.clear();
                    // Winners are scattered over the sphere array: ask for
                    // those of a pixel a little ahead (a slot of an empty
                    // sample is stale but in range, and a prefetch is
                    // harmless anyway).
                    let ahead = first_row + (x + PREFETCH_PIXELS) * s;
                    for &sl in slot.get(ahead..ahead + s).unwrap_or_default() {
                        prefetch(self.scene.prims.as_ptr().wrapping_add(sl as usize));
                    }
                    if misses_silent && col_hit[x * s..(x + 1) * s].iter().all(|&h| h == 0) {
                        sink(x as u32, y, &samples);
                        continue;
                    }
                    for row in py..py + s {
                        let at = (row - r0) * stride;
                        for col in x * s..(x + 1) * s {
                            make(self, key[at + col], slot[at + col], col, row, &mut samples);
                        }
                    }
                    sink(x as u32, y, &samples);
                }
            }
            r0 = r1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndfi_math::SplitMix64;
    use ndfi_particles::ParticleSet;

    use crate::camera::ViewBasis;

    /// Occlusion culling and the AVX2 kernel change nothing: on a dense
    /// slab (where culling skips most spheres) and a sparse gas, at several
    /// views and sample counts, every band's keys and slots equal those
    /// of the portable kernel without culling, bit for bit.
    #[test]
    fn culling_and_avx2_change_no_sample() {
        use ndfi_particles::synth::SynthKind;
        let mut culled_some = false;
        for (kind, n) in [
            ("slab", 40_000),
            ("gas", 20_000),
            ("sphere-sawtooth", 30_000),
        ] {
            let set = SynthKind::parse(kind, n).unwrap().generate(3);
            let scene = Scene::new(&set);
            let frame = set.bounding_sphere();
            for (az, el, s) in [(30.0, 20.0, 4), (200.0, -60.0, 3), (0.0, 90.0, 1)] {
                let cam = Camera::ortho(frame, ViewBasis::from_az_el(az, el), 61, 61);
                let Camera::Ortho(c) = &cam else {
                    unreachable!()
                };
                let view = OrthoView::new(&scene, &cam, c, Strata::full(s), 0..61);
                let nbands = view.ys.len().div_ceil(view.band_rows);
                for band in 0..nbands {
                    let (r0, r1) = (
                        band * view.band_rows,
                        ((band + 1) * view.band_rows).min(view.ys.len()),
                    );
                    let mut want = Scratch::default();
                    view.rasterise_with::<false>(None, band, r0, r1, &mut want);
                    let mut got = Scratch::default();
                    view.rasterise_with::<true>(None, band, r0, r1, &mut got);
                    let same = |a: &Scratch, b: &Scratch| {
                        let (a, b) = (&a.zbuf, &b.zbuf);
                        a.key()
                            .iter()
                            .map(|k| k.to_bits())
                            .eq(b.key().iter().map(|k| k.to_bits()))
                            && (0..a.key().len()).all(|i| {
                                // An empty sample's slot is never read.
                                a.key()[i] == f32::INFINITY || a.slot()[i] == b.slot()[i]
                            })
                    };
                    assert!(
                        same(&want, &got),
                        "{kind} az {az} s {s} band {band}: culling changed samples"
                    );
                    culled_some |= got.far.iter().any(|f| f.is_finite());
                    if let Some(avx2) = Avx2::detect() {
                        let mut avx = Scratch::default();
                        view.rasterise_avx2(avx2, band, r0, r1, &mut avx);
                        assert!(
                            same(&want, &avx),
                            "{kind} az {az} s {s} band {band}: AVX2 changed samples"
                        );
                    }
                }
            }
        }
        assert!(
            culled_some,
            "no tile ever became full: culling was not exercised"
        );
    }

    /// The bake's light sampler sees exactly the view normals of the full
    /// hits, sample for sample, for small discs (plain framing) and wide ones
    /// (zoomed in, windows cutting discs), at 1 and 3 samples a side.
    #[test]
    fn view_normals_are_the_hits_view_normals() {
        let mut rng = SplitMix64::new(8);
        let pos: Vec<[f32; 3]> = (0..3000)
            .map(|_| [0; 3].map(|_| rng.next_f32() * 10.0 - 5.0))
            .collect();
        let set = ParticleSet::from_positions(&pos, 0.3);
        let scene = Scene::new(&set);
        let frame = set.bounding_sphere();
        let mut hits = 0;
        for (zoom, s) in [(1.0, 1), (1.0, 3), (6.0, 3)] {
            let Camera::Ortho(mut oc) =
                Camera::ortho(frame, ViewBasis::from_az_el(30.0, 20.0), 37, 29)
            else {
                unreachable!()
            };
            oc.zoom = zoom;
            let cam = Camera::Ortho(oc);
            let sampler = scene.sampler(&cam, s);
            let mut full = Vec::new();
            sampler.trace_rows(0..29, &mut |x, y, hs| {
                full.push((
                    x,
                    y,
                    hs.iter()
                        .map(|h| h.map(|h| h.view_normal))
                        .collect::<Vec<_>>(),
                ))
            });
            let mut light = Vec::new();
            sampler.view_normals(0..29, &mut |x, y, ns| {
                let lifted = ns.iter().map(|&[nx, ny]| {
                    let nz = (1.0 - nx * nx - ny * ny).max(0.0).sqrt();
                    Vec3::new(nx as f64, ny as f64, nz as f64)
                });
                light.push((x, y, lifted.collect::<Vec<_>>()))
            });
            let full: Vec<_> = full
                .into_iter()
                .map(|(x, y, ns)| (x, y, ns.into_iter().flatten().collect::<Vec<_>>()))
                .collect();
            assert!(full == light, "zoom {zoom}, s {s}");
            hits += light.iter().map(|p| p.2.len()).sum::<usize>();
        }
        assert!(hits > 1000, "too few hits to mean anything: {hits}");
    }
}
