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
//! has it, else two SSE2 quads; the same bits either way). A cluster or
//! sphere whose nearest possible key lies behind every sample of the
//! occlusion tiles (8 columns × 4 rows) it spans is skipped, which is what
//! makes dense scenes cheap. Hits are made from each sample's winner with
//! DESIGN §3's normal.
//!
//! Memory per view: the sample coordinates, a few words per cluster and per
//! (cluster, band) pair, and one band's z-buffer (and one cluster's
//! projections, about 2.3 KiB) per running task.

use std::ops::Range;

use ndfi_math::Vec3;
use rayon::prelude::*;

use crate::bvh::{order_bits, Cluster, Prim};
use crate::camera::{Camera, OrthoCamera};
use crate::sample::sample_offset;
use crate::splat::{grid_cells, grid_span};
use crate::trace::{Hit, Scene, CLUSTER};

type V3 = [f32; 3];

/// Target samples in one band's z-buffer (12 bytes each: 768 KiB, in L2;
/// taller bands re-project fewer of the clusters that straddle two).
const BAND_SAMPLES: usize = 1 << 16;
/// Sample rows per tile of the occlusion test's far keys; a tile's columns
/// are one aligned [`LANES`] window. Small tiles matter: one empty sample
/// (a pinhole between particles) makes its whole tile's far key infinite.
const TILE_ROWS: usize = 4;
/// Widest column range tested whole (no per-row chord); z-buffer rows and
/// `xs` carry at least this many padding columns past the view's, for the
/// overhang of a row's last aligned window.
const LANES: usize = 8;

#[inline(always)]
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The inverse of [`order_bits`].
#[inline(always)]
fn from_order_bits(o: u32) -> f32 {
    f32::from_bits(if o >> 31 == 1 { o & 0x7fff_ffff } else { !o })
}

/// Largest key of tile (`tr`, `tc`) of a z-buffer of `rows` rows (`stride`
/// a row), `INFINITY` as soon as one of its samples is still empty (the
/// common case of sparse views, hence the early exit). The padding columns
/// hold `-INFINITY` keys, which never count. Keys are never NaN.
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

/// Asks for the cache line at `at` (reads nothing, cannot fault).
#[inline(always)]
fn prefetch<T>(at: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is only a hint; any address is allowed.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(at.cast())
    };
}

/// One sphere as the depth test sees it: view-space centre, squared radius,
/// particle id (for ties) and slot in `prims`.
#[derive(Clone, Copy)]
struct Disc {
    at: V3,
    r2: f32,
    pid: u32,
    me: u32,
}

/// Of the lanes in `tie` (bit `l`: lane `l`'s key equals the disc's, inside
/// the disc), those whose current winner has a higher particle id than the
/// disc's, as a bit mask. Exact ties are rare, so the z-buffer holds slots
/// only and the ids are looked up here.
#[cold]
#[inline(never)]
fn lower_id_lanes(tie: u32, pid: u32, slots: &[u32], prims: &[Prim]) -> u32 {
    let mut wins = 0;
    for (l, &sl) in slots.iter().enumerate() {
        if tie >> l & 1 == 1 && pid < prims[sl as usize].id {
            wins |= 1 << l;
        }
    }
    wins
}

/// Depth-tests `d` on the first `4·quads` samples of `xs` (plane `u`s of one
/// row, `dy` below the disc centre), keeping each sample's nearest in
/// `key`/`slot` (slices from the same first column; the ids of a tie come
/// from `prims`). Testing samples outside the disc is harmless: the exact
/// test decides.
#[inline(always)]
fn depth_test(
    d: Disc,
    dy: f32,
    quads: usize,
    xs: &[f32],
    key: &mut [f32],
    slot: &mut [u32],
    prims: &[Prim],
) {
    let n = 4 * quads;
    let (xs, key, slot) = (&xs[..n], &mut key[..n], &mut slot[..n]);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86_64; every access is an unaligned 4-lane
    // load or store within the first `n` elements of a slice of length `n`.
    unsafe {
        use std::arch::x86_64::*;
        let ax = _mm_set1_ps(d.at[0]);
        let az = _mm_set1_ps(d.at[2]);
        let dy2 = _mm_set1_ps(dy * dy);
        let r2 = _mm_set1_ps(d.r2);
        let neg = _mm_set1_ps(-0.0);
        let inf = _mm_set1_ps(f32::INFINITY);
        let me = _mm_set1_epi32(d.me as i32);
        for q in 0..quads {
            let o = 4 * q;
            let dx = _mm_sub_ps(_mm_loadu_ps(xs.as_ptr().add(o)), ax);
            let d2 = _mm_add_ps(_mm_mul_ps(dx, dx), dy2);
            // Key: −(ω-depth of the surface point), the sign flipped as `-x` does.
            let z = _mm_xor_ps(_mm_add_ps(az, _mm_sqrt_ps(_mm_sub_ps(r2, d2))), neg);
            let inside = _mm_cmplt_ps(d2, r2);
            let z = _mm_or_ps(_mm_and_ps(inside, z), _mm_andnot_ps(inside, inf));
            let kp = key.as_mut_ptr().add(o);
            let sp = slot.as_mut_ptr().add(o) as *mut __m128i;
            let (k, sl) = (_mm_loadu_ps(kp), _mm_loadu_si128(sp));
            let mut wf = _mm_cmplt_ps(z, k);
            let tie = _mm_movemask_ps(_mm_and_ps(_mm_cmpeq_ps(z, k), inside)) as u32;
            if tie != 0 {
                let won = lower_id_lanes(tie, d.pid, &slot[o..o + 4], prims);
                let lanes = [0, 1, 2, 3].map(|l| -((won >> l & 1) as i32));
                wf = _mm_or_ps(wf, _mm_castsi128_ps(_mm_loadu_si128(lanes.as_ptr().cast())));
            }
            let wins = _mm_castps_si128(wf);
            _mm_storeu_ps(kp, _mm_or_ps(_mm_and_ps(wf, z), _mm_andnot_ps(wf, k)));
            _mm_storeu_si128(
                sp,
                _mm_or_si128(_mm_and_si128(wins, me), _mm_andnot_si128(wins, sl)),
            );
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for ((k, sl), &x) in key.iter_mut().zip(slot).zip(xs) {
        let dx = x - d.at[0];
        let d2 = dx * dx + dy * dy;
        let z = -(d.at[2] + (d.r2 - d2).sqrt());
        // The select drops the NaN of a sample outside the disc.
        let z = if d2 < d.r2 { z } else { f32::INFINITY };
        let wins = z < *k || z == *k && d2 < d.r2 && d.pid < prims[*sl as usize].id;
        *k = if wins { z } else { *k };
        *sl = if wins { d.me } else { *sl };
    }
}

/// [`depth_test`] on the 8 samples at `xs`, `key` and `slot` at once with
/// AVX2: the same operations lane for lane (no fused multiply-add), so the
/// same keys and slots. Pointers, not slices: the rasteriser checks a
/// disc's whole span once instead of every window.
///
/// # Safety
/// The CPU has AVX2; 8 values are readable at `xs` and writable at `key`
/// and `slot`, which no other reference covers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn depth_test8(
    d: Disc,
    dy: f32,
    xs: *const f32,
    key: *mut f32,
    slot: *mut u32,
    prims: &[Prim],
) {
    use std::arch::x86_64::*;
    let ax = _mm256_set1_ps(d.at[0]);
    let az = _mm256_set1_ps(d.at[2]);
    let dy2 = _mm256_set1_ps(dy * dy);
    let r2 = _mm256_set1_ps(d.r2);
    let neg = _mm256_set1_ps(-0.0);
    let inf = _mm256_set1_ps(f32::INFINITY);
    let me = _mm256_set1_epi32(d.me as i32);
    // SAFETY (loads and stores): 8 lanes, as the caller promises.
    let dx = _mm256_sub_ps(_mm256_loadu_ps(xs), ax);
    let d2 = _mm256_add_ps(_mm256_mul_ps(dx, dx), dy2);
    let z = _mm256_xor_ps(
        _mm256_add_ps(az, _mm256_sqrt_ps(_mm256_sub_ps(r2, d2))),
        neg,
    );
    let inside = _mm256_cmp_ps::<_CMP_LT_OQ>(d2, r2);
    let z = _mm256_blendv_ps(inf, z, inside);
    let (kp, sp) = (key, slot as *mut __m256i);
    let (k, sl) = (_mm256_loadu_ps(kp), _mm256_loadu_si256(sp));
    let mut wf = _mm256_cmp_ps::<_CMP_LT_OQ>(z, k);
    let tie = _mm256_movemask_ps(_mm256_and_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(z, k), inside)) as u32;
    if tie != 0 {
        let won = lower_id_lanes(tie, d.pid, std::slice::from_raw_parts(slot, 8), prims);
        let lanes: [i32; 8] = std::array::from_fn(|l| -((won >> l & 1) as i32));
        wf = _mm256_or_ps(
            wf,
            _mm256_castsi256_ps(_mm256_loadu_si256(lanes.as_ptr().cast())),
        );
    }
    let wins = _mm256_castps_si256(wf);
    // And/or selects rather than blends: LLVM turns a blend-then-store of
    // the loaded value into a masked store, which cannot forward to the
    // next disc's load of the same window.
    _mm256_storeu_ps(
        kp,
        _mm256_or_ps(_mm256_and_ps(wf, z), _mm256_andnot_ps(wf, k)),
    );
    _mm256_storeu_si256(
        sp,
        _mm256_or_si256(_mm256_and_si256(wins, me), _mm256_andnot_si256(wins, sl)),
    );
}

/// A buffer of 4-byte values whose start is 32-byte aligned, so that with a
/// row stride of a multiple of [`LANES`] every aligned 8-lane (or 4-lane)
/// window of the z-buffer is one naturally aligned access. Successive discs
/// of a cluster then load exactly what the previous one stored (store
/// forwarding works), where unaligned overlapping windows stalled.
#[derive(Default)]
struct Aligned<T: Copy + Default> {
    lanes: Vec<Lane8<T>>,
}

#[derive(Clone, Copy, Default)]
#[repr(C, align(32))]
struct Lane8<T>([T; 8]);

impl<T: Copy + Default> Aligned<T> {
    /// `n` copies of `fill` (rounded up to whole lanes).
    fn fill(&mut self, n: usize, fill: T) {
        self.lanes.clear();
        self.lanes.resize(n.div_ceil(8), Lane8([fill; 8]));
    }

    /// At least `n` values (rounded up to whole lanes), those already there kept.
    fn grow(&mut self, n: usize) {
        self.lanes
            .resize(self.lanes.len().max(n.div_ceil(8)), Lane8::default());
    }
}

impl<T: Copy + Default> std::ops::Deref for Aligned<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        // SAFETY: `Lane8<T>` is `repr(C)` around `[T; 8]`, 32 bytes for the
        // 4-byte `T`s used here, so the lanes are `8·len` contiguous `T`s.
        unsafe { std::slice::from_raw_parts(self.lanes.as_ptr().cast(), self.lanes.len() * 8) }
    }
}

impl<T: Copy + Default> std::ops::DerefMut for Aligned<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        // SAFETY: as in `deref`.
        unsafe {
            std::slice::from_raw_parts_mut(self.lanes.as_mut_ptr().cast(), self.lanes.len() * 8)
        }
    }
}

/// Per-task buffers of [`OrthoView::rasterise`].
#[derive(Default)]
struct Scratch {
    /// Nearest key of each sample (`INFINITY`: none yet) and its winner's
    /// slot in `prims` (meaningless while the key is infinite). 8 bytes a
    /// sample keep a band in L2; the tie rule's ids come from `prims`.
    key: Aligned<f32>,
    slot: Aligned<u32>,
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
        let cols = xs.len();
        // Whole pairs of pixel rows: the bake makes each band's next mip
        // level from it.
        let band_rows = 2 * su * (BAND_SAMPLES / cols.max(1) / (2 * su)).max(1);
        let mut xs = xs;
        xs.resize((cols + LANES).next_multiple_of(LANES), f32::INFINITY);
        let f32v = |v: Vec3| [v.x as f32, v.y as f32, v.z as f32];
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
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.rasterise_avx2(band, r0, r1, scratch) };
        }
        self.rasterise_with::<false, true>(band, r0, r1, scratch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn rasterise_avx2(&self, band: usize, r0: usize, r1: usize, scratch: &mut Scratch) {
        self.rasterise_with::<true, true>(band, r0, r1, scratch)
    }

    /// `CULL = false` skips the occlusion tests (for the test that culling
    /// changes nothing).
    #[inline(always)]
    fn rasterise_with<const AVX2: bool, const CULL: bool>(
        &self,
        band: usize,
        r0: usize,
        r1: usize,
        scratch: &mut Scratch,
    ) {
        let (cols, stride) = (self.cols, self.stride());
        scratch.clear(r1 - r0, stride, self.cols);
        let Scratch { key, slot, far } = scratch;
        let prims = &self.scene.prims[..];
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
                    // The common case of a dense view: one or two aligned
                    // 8-lane windows a row, no per-row chord (samples outside
                    // the disc get infinite `z`).
                    let w0 = cs.0 & !(LANES - 1);
                    let windows = if cs.1 - w0 < LANES { 1 } else { 2 };
                    // The whole span at once, not window by window.
                    let end = (z - r0) * stride + w0 + windows * LANES;
                    assert!(
                        end <= key.len().min(slot.len()) && w0 + windows * LANES <= self.xs.len()
                    );
                    // The span's first and last rows (its slack) are often
                    // wholly outside the disc: dropped by selects, not by a
                    // branch per row, which was mispredicted. A row with
                    // `dy² ≥ r²` has no sample inside (`dx² + dy² ≥ dy²` in
                    // f32 too), so skipping it changes nothing.
                    let outside = |row: usize| {
                        let dy = self.ys[row] - at[1];
                        dy * dy >= d.r2
                    };
                    let (a, z) = (a + outside(a) as usize, z as isize - outside(z) as isize);
                    for row in a..(z + 1).max(a as isize) as usize {
                        let dy = self.ys[row] - at[1];
                        for w in 0..windows {
                            let c = w0 + w * LANES;
                            let o = (row - r0) * stride + c;
                            #[cfg(target_arch = "x86_64")]
                            if AVX2 {
                                // SAFETY: only instantiated from `rasterise_avx2`;
                                // `o + 8 ≤ end` and `c + 8` are within the
                                // slices (checked above), and nothing else
                                // borrows them.
                                unsafe {
                                    depth_test8(
                                        d,
                                        dy,
                                        self.xs.as_ptr().add(c),
                                        key.as_mut_ptr().add(o),
                                        slot.as_mut_ptr().add(o),
                                        prims,
                                    )
                                };
                                continue;
                            }
                            let xs = &self.xs[c..c + LANES];
                            let (kk, ss) = (&mut key[o..o + LANES], &mut slot[o..o + LANES]);
                            depth_test(d, dy, LANES / 4, xs, kk, ss, prims);
                        }
                    }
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
                    // Aligned quads (see `Aligned`); the padding takes the overhang.
                    let c0 = c0 & !3;
                    let o = (row - r0) * stride + c0;
                    depth_test(
                        d,
                        dy,
                        (c1 - c0) / 4 + 1,
                        &self.xs[c0..],
                        &mut key[o..],
                        &mut slot[o..],
                        prims,
                    );
                }
            }
            // Refresh the far keys of the tiles the cluster may have lowered
            // (only samples inside a disc, which its spans cover, can be).
            if t0 <= t1 {
                for tr in ta / TILE_ROWS..tz / TILE_ROWS + 1 {
                    for tc in t0 / LANES..t1 / LANES + 1 {
                        far[tr * tcols + tc] = tile_far(key, stride, rows, tr, tc);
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

    /// DESIGN §3's view-plane normal `(d_x/r, d_y/r)` of sample (`col`,
    /// view-local `row`) on the disc [`Self::plane_disc`] gave;
    /// `n_z = sqrt(1 − n_x² − n_y²)`.
    #[inline(always)]
    fn plane_normal(&self, [cu, cv, r]: [f32; 3], col: usize, row: usize) -> [f32; 2] {
        [(self.xs[col] - cu) / r, (self.ys[row] - cv) / r]
    }

    /// DESIGN §3's view normal of sample (`col`, view-local `row`) on `p`:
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
        // Neighbouring samples mostly share a winner: its projected disc is
        // kept (the same dot products, so the same bits).
        let mut last = (u32::MAX, [0.0f32; 3]);
        self.emit_rows(
            rows,
            true,
            |v, key, slot, col, row, out| {
                if key == f32::INFINITY {
                    return;
                }
                if last.0 != slot {
                    last = (slot, v.plane_disc(&v.scene.prims[slot as usize]));
                }
                out.push(v.plane_normal(last.1, col, row));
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
                scratch.clear(r1 - r0, stride, self.cols);
            } else {
                self.rasterise(band, r0, r1, &mut scratch);
            }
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
                        for (h, &k) in col_hit.iter_mut().zip(&scratch.key[at..at + self.cols]) {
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
                    for &sl in scratch.slot.get(ahead..ahead + s).unwrap_or_default() {
                        prefetch(self.scene.prims.as_ptr().wrapping_add(sl as usize));
                    }
                    if misses_silent && col_hit[x * s..(x + 1) * s].iter().all(|&h| h == 0) {
                        sink(x as u32, y, &samples);
                        continue;
                    }
                    for row in py..py + s {
                        let at = (row - r0) * stride;
                        for col in x * s..(x + 1) * s {
                            make(
                                self,
                                scratch.key[at + col],
                                scratch.slot[at + col],
                                col,
                                row,
                                &mut samples,
                            );
                        }
                    }
                    sink(x as u32, y, &samples);
                }
            }
            r0 = r1;
        }
    }
}

impl Scratch {
    /// An empty z-buffer of `rows × stride` samples, of which the first
    /// `cols` a row are the view's: the padding ones get `-INFINITY` keys,
    /// which no disc beats and every far key ignores. Slots are left as
    /// they are: an empty sample's is never read.
    fn clear(&mut self, rows: usize, stride: usize, cols: usize) {
        let n = rows * stride;
        self.slot.grow(n);
        self.key.fill(n, f32::INFINITY);
        for row in self.key.chunks_exact_mut(stride) {
            row[cols..].fill(f32::NEG_INFINITY);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndfi_math::SplitMix64;
    use ndfi_particles::ParticleSet;

    use crate::camera::ViewBasis;

    /// The scalar statement of the depth test's rule (DESIGN §3 key, ties to
    /// the lower particle id), which the vector kernel must match bit for bit.
    fn depth_test_scalar(d: Disc, dy: f32, xs: &[f32], key: &mut [f32], id: &mut [u32]) {
        for ((k, i), &x) in key.iter_mut().zip(id).zip(xs) {
            let dx = x - d.at[0];
            let d2 = dx * dx + dy * dy;
            if d2 < d.r2 {
                let z = -(d.at[2] + (d.r2 - d2).sqrt());
                if z < *k || (z == *k && d.pid < *i) {
                    (*k, *i) = (z, d.pid);
                }
            }
        }
    }

    /// Random discs over a row of samples whose keys are partly those discs'
    /// own keys (exact ties), with winners' ids on both sides of the disc's
    /// (some above `i32::MAX`): the kernels keep the
    /// same key bits as the scalar rule, and their slots name the same ids.
    #[test]
    fn depth_test_kernel_is_the_scalar_rule() {
        let mut rng = SplitMix64::new(5);
        let n = 4 * 3;
        let xs: Vec<f32> = (0..n).map(|c| c as f32 * 0.25 - 1.5).collect();
        let (mut changed, mut ties) = (0, 0);
        let mut avx2_checked = false;
        for round in 0..2000 {
            let d = Disc {
                at: [rng.next_f32() - 0.5, 0.0, rng.next_f32() - 0.5],
                r2: rng.next_f32() * 2.0,
                pid: rng.next_u64() as u32 >> (round % 2),
                me: (n + round) as u32,
            };
            let dy = rng.next_f32() - 0.5;
            let key: Vec<f32> = (0..n)
                .map(|c| match rng.next_u64() % 4 {
                    0 => f32::INFINITY,
                    // The disc's own key there: a tie if inside.
                    1 => {
                        let dx = xs[c] - d.at[0];
                        -(d.at[2] + (d.r2 - (dx * dx + dy * dy)).sqrt())
                    }
                    _ => rng.next_f32() * 2.0 - 1.0,
                })
                .map(|k| if k.is_nan() { f32::INFINITY } else { k })
                .collect();
            let id: Vec<u32> = (0..n)
                .map(|_| {
                    d.pid
                        .wrapping_add(rng.next_u64() as u32 % 3)
                        .wrapping_sub(1)
                })
                .collect();
            // Sample `c`'s winner is in slot `c`, with id `id[c]`.
            let prims: Vec<Prim> = id
                .iter()
                .map(|&id| Prim {
                    c: [0.0; 3],
                    r: 0.0,
                    id,
                })
                .collect();
            let slot: Vec<u32> = (0..n as u32).collect();
            let (mut want_key, mut want_id) = (key.clone(), id.clone());
            depth_test_scalar(d, dy, &xs, &mut want_key, &mut want_id);
            // The 4-lane kernel on all samples; where the CPU has AVX2, the
            // 8-lane one on the first 8 and the 4-lane one on the rest.
            let mut results = Vec::new();
            let (mut k4, mut s4) = (key.clone(), slot.clone());
            depth_test(d, dy, n / 4, &xs, &mut k4, &mut s4, &prims);
            results.push(("sse", k4, s4));
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let (mut k8, mut s8) = (key.clone(), slot.clone());
                assert!(xs.len() >= 8 && k8.len() >= 8 && s8.len() >= 8);
                // SAFETY: the CPU has AVX2; 8 values at each (checked).
                unsafe {
                    depth_test8(d, dy, xs.as_ptr(), k8.as_mut_ptr(), s8.as_mut_ptr(), &prims)
                };
                depth_test(d, dy, 1, &xs[8..], &mut k8[8..], &mut s8[8..], &prims);
                results.push(("avx2", k8, s8));
                avx2_checked = true;
            }
            for (name, got_key, got_slot) in results {
                for c in 0..n {
                    let at = format!("{name} round {round} col {c}");
                    assert_eq!(got_key[c].to_bits(), want_key[c].to_bits(), "{at}");
                    let took = got_slot[c] == d.me;
                    assert!(took || got_slot[c] == c as u32, "{at}: foreign slot");
                    if got_key[c] != f32::INFINITY {
                        let got_id = if took { d.pid } else { id[c] };
                        assert_eq!(got_id, want_id[c], "{at}");
                    }
                    changed += took as usize;
                    ties += (took && got_key[c] == key[c]) as usize;
                }
            }
        }
        assert!(
            changed > 1000 && ties > 100,
            "too few samples taken to mean anything: {changed}, ties {ties}"
        );
        // Say so when this CPU could not check the AVX2 kernel.
        if !avx2_checked {
            eprintln!("SKIPPED: no AVX2 on this CPU; the 8-lane depth test is unchecked here");
        }
    }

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
                let view = OrthoView::new(&scene, &cam, c, s, 0..61);
                let nbands = view.ys.len().div_ceil(view.band_rows);
                for band in 0..nbands {
                    let (r0, r1) = (
                        band * view.band_rows,
                        ((band + 1) * view.band_rows).min(view.ys.len()),
                    );
                    let mut want = Scratch::default();
                    view.rasterise_with::<false, false>(band, r0, r1, &mut want);
                    let mut got = Scratch::default();
                    view.rasterise_with::<false, true>(band, r0, r1, &mut got);
                    let same = |a: &Scratch, b: &Scratch| {
                        a.key
                            .iter()
                            .map(|k| k.to_bits())
                            .eq(b.key.iter().map(|k| k.to_bits()))
                            && (0..a.key.len()).all(|i| {
                                // An empty sample's slot is never read.
                                a.key[i] == f32::INFINITY || a.slot[i] == b.slot[i]
                            })
                    };
                    assert!(
                        same(&want, &got),
                        "{kind} az {az} s {s} band {band}: culling changed samples"
                    );
                    culled_some |= got.far.iter().any(|f| f.is_finite());
                    #[cfg(target_arch = "x86_64")]
                    if std::arch::is_x86_feature_detected!("avx2") {
                        let mut avx = Scratch::default();
                        // SAFETY: the CPU has AVX2.
                        unsafe { view.rasterise_avx2(band, r0, r1, &mut avx) };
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
