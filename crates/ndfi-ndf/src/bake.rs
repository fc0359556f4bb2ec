//! The NDF bake (docs/design.md §3): for each view, the ray caster's `S×S` samples of
//! every pixel are binned by their visible normal, then the mip chain is built
//! and the view's slices of every level are streamed to the file.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use ndfi_math::{NormalBins, Vec3, ViewGrid};
use ndfi_particles::{BoundingSphere, ParticleSet};
use ndfi_raycast::{Camera, Sampler, Scene, ViewBasis};

use crate::hits::ViewHits;
use rayon::prelude::*;

use crate::error::{NdfError, Result};
use crate::format::ImposterSink;
use crate::header;
use crate::layout::{level_resolutions, level_sizes};
use crate::params::{BakeParams, Repr, BUFFER_SETS, UP};
use crate::sparse::canonical_mips;

/// What a finished bake did.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeSummary {
    pub path: PathBuf,
    /// Side length of every level, finest first.
    pub level_res: Vec<u32>,
    pub views: usize,
    /// Size of the file written.
    pub file_bytes: u64,
    /// Samples traced: `V²·(W·S)²`.
    pub samples: u64,
    /// Samples that hit a sphere.
    pub hits: u64,
    /// See [`BakeParams::peak_slice_bytes`].
    pub peak_slice_bytes: u64,
    /// Memory held by the scene (spheres and tree).
    pub scene_bytes: u64,
    pub seconds: f64,
}

impl BakeSummary {
    /// Of a bake of `params` into `out` that wrote `file`, sampling a scene
    /// of `scene_bytes`, started at `start`.
    pub fn new(
        out: &Path,
        params: &BakeParams,
        file: FileBake,
        scene_bytes: u64,
        start: Instant,
    ) -> BakeSummary {
        let views = (params.views as usize).pow(2);
        let per_side = params.res as u64 * params.spp as u64;
        BakeSummary {
            path: out.to_path_buf(),
            level_res: level_resolutions(params.res),
            views,
            file_bytes: file.file_bytes,
            samples: views as u64 * per_side * per_side,
            hits: file.hits,
            peak_slice_bytes: params.peak_slice_bytes(),
            scene_bytes,
            seconds: start.elapsed().as_secs_f64(),
        }
    }
}

/// The orthographic camera of view direction `omega`, framed by `frame`
/// exactly as every other ndfi renderer frames it.
pub fn view_camera(frame: BoundingSphere, omega: Vec3, res: u32) -> Camera {
    Camera::ortho(frame, ViewBasis::from_direction(omega, UP), res, res)
}

/// Every level of one view into `levels` (finest first, level `l` being
/// `[W_l, W_l, B, B]` row-major; `NDF[p][b] = count/S²` at level 0, each
/// coarser level [`downsample_ndf`] of the one before); returns the number
/// of hits.
///
/// The view is prepared once ([`Scene::sampler`]), then sampled in parallel
/// over the sampler's bands of rows; each pixel's bins are integer counts
/// divided once, so the result is bit-identical for any thread count. A
/// band's level-1 rows are made as soon as its level-0 rows are, while they
/// are still in cache. Every element is written exactly once, so `levels`
/// may hold an earlier view.
///
/// # Panics
/// If `levels` are not the sizes [`level_resolutions`] gives for W.
pub fn bake_view(
    scene: &Scene,
    cam: &Camera,
    spp: u32,
    bins: &NormalBins,
    levels: &mut [Vec<f32>],
) -> u64 {
    let (w, h) = (cam.width() as usize, cam.height() as usize);
    let mut unknown = [vec![false; w * h], vec![false; (w / 2) * (h / 2)]];
    bake_sampled(&scene.sampler(cam, spp), bins, levels, &mut unknown, None)
}

/// What the per-view loop samples: a prepared view whose hits arrive as
/// view-plane normals `(n_x, n_y)` in pixel order (a [`Sampler`], or the
/// live NDF's perspective sampler that expresses them per block).
/// Where [`ViewSamples::view_normals`] hands each pixel's normals.
pub(crate) type NormalSink<'a> = dyn FnMut(u32, u32, &[[f32; 2]]) + 'a;
/// Where [`ViewSamples::view_samples`] hands each pixel's normals and
/// particle indices.
pub(crate) type SampleSink<'a> = dyn FnMut(u32, u32, &[[f32; 2]], &[u32]) + 'a;

pub(crate) trait ViewSamples: Sync {
    fn camera(&self) -> &Camera;
    /// Samples taken per pixel side.
    fn spp(&self) -> u32;
    fn band_pixels(&self) -> u32;
    fn view_normals(&self, rows: std::ops::Range<u32>, sink: &mut NormalSink<'_>);
    /// [`Self::view_normals`] with each hit's particle index.
    fn view_samples(&self, rows: std::ops::Range<u32>, sink: &mut SampleSink<'_>);
}

impl ViewSamples for Sampler<'_> {
    fn camera(&self) -> &Camera {
        Sampler::camera(self)
    }
    fn spp(&self) -> u32 {
        Sampler::spp(self)
    }
    fn band_pixels(&self) -> u32 {
        Sampler::band_pixels(self)
    }
    fn view_normals(&self, rows: std::ops::Range<u32>, sink: &mut NormalSink<'_>) {
        Sampler::view_normals(self, rows, &mut |x, y, n| sink(x, y, n))
    }
    fn view_samples(&self, rows: std::ops::Range<u32>, sink: &mut SampleSink<'_>) {
        Sampler::view_samples(self, rows, &mut |x, y, n, i| sink(x, y, n, i))
    }
}

/// One view's slice of every level, reused view after view, and which
/// pixels of levels 0 and 1 are known to hold zeros: an empty pixel that
/// was empty in the set's last view too is not written again. Rewriting the
/// zeros of a sparse view's empty pixels was a sixth of the bake.
pub(crate) struct ViewSlices {
    pub levels: Vec<Vec<f32>>,
    pub zero: [Vec<bool>; 2],
    /// The colour sums of each level (`3·B²` a pixel), or none.
    pub color: Vec<Vec<f32>>,
}

impl ViewSlices {
    /// All zeros, for levels of `(width, height)` `sizes` (finest first).
    pub fn new(sizes: &[(u32, u32)], b2: usize) -> Self {
        let levels: Vec<Vec<f32>> = sizes
            .iter()
            .map(|&(w, h)| vec![0.0f32; w as usize * h as usize * b2])
            .collect();
        let (w, h) = (sizes[0].0 as usize, sizes[0].1 as usize);
        let zero = [vec![true; w * h], vec![true; (w / 2) * (h / 2)]];
        ViewSlices {
            levels,
            zero,
            color: Vec::new(),
        }
    }

    /// With colour levels, all zeros.
    pub fn with_color(mut self) -> Self {
        self.color = self.levels.iter().map(|l| vec![0.0; 3 * l.len()]).collect();
        self
    }
}

/// `v` (rows of `row` elements) cut into `parts` runs of `rows` rows, the
/// last ones shorter or empty where `v` runs out.
fn row_runs<T>(mut v: &mut [T], parts: usize, rows: usize, row: usize) -> Vec<&mut [T]> {
    (0..parts)
        .map(|_| {
            let n = (rows * row).min(v.len() / row.max(1) * row);
            let (mine, rest) = std::mem::take(&mut v).split_at_mut(n);
            v = rest;
            mine
        })
        .collect()
}

/// [`bake_view`] of a view already prepared, so that the next view's
/// preparation (partly serial) can overlap this one's sampling. `zero`:
/// pixels of levels 0 and 1 known to be all zeros (kept up to date).
pub(crate) fn bake_sampled(
    sampler: &(impl ViewSamples + ?Sized),
    bins: &NormalBins,
    levels: &mut [Vec<f32>],
    zero: &mut [Vec<bool>; 2],
    color: Option<ColorLevels<'_>>,
) -> u64 {
    let cam = sampler.camera();
    let (w, h, spp) = (cam.width() as usize, cam.height() as usize, sampler.spp());
    let b2 = bins.len();
    let sizes = level_sizes(w as u32, h as u32);
    // A caller may keep fewer levels (a perspective live NDF stops at its
    // block size), never other sizes.
    assert!(
        !levels.is_empty()
            && levels.len() <= sizes.len()
            && levels
                .iter()
                .zip(&sizes)
                .all(|(l, &(lw, lh))| l.len() == lw as usize * lh as usize * b2),
        "level slice lengths"
    );
    // Whole pairs of rows, so that every band makes its own level-1 rows.
    let band = (sampler.band_pixels() as usize).next_multiple_of(2);
    let s2 = (spp * spp) as f32;
    assert!(zero[0].len() == w * h && zero[1].len() == (w / 2) * (h / 2));
    let n_levels = levels.len();
    let (level0, coarser) = levels.split_first_mut().expect("level 0");
    // Level-1 rows of each band (none past the last whole pair, nor at W 1).
    let (w1, bands) = (w / 2, h.div_ceil(band));
    let has_level1 = !coarser.is_empty();
    let level1 = row_runs(
        coarser.first_mut().map_or(&mut [][..], |l| &mut l[..]),
        bands,
        band / 2,
        w1 * b2,
    );
    let [zero0, zero1] = zero;
    // Without a level 1 (a side of 1, or a caller keeping level 0 only)
    // its known-zero map stays as it is.
    let zero1 = if has_level1 {
        row_runs(zero1, bands, band / 2, w1)
    } else {
        row_runs(&mut [][..], bands, band / 2, w1)
    };
    // Colour: `3·B²` values a pixel (channel-major), the same bands; none
    // without colour.
    let c2 = 3 * b2;
    let (albedo, mut color_levels) = match color {
        Some(c) => {
            assert!(
                c.levels.len() == n_levels
                    && c.levels
                        .iter()
                        .zip(&sizes)
                        .all(|(c, &(lw, lh))| c.len() == lw as usize * lh as usize * c2),
                "colour level lengths"
            );
            (Some(c.albedo), Some(c.levels))
        }
        None => (None, None),
    };
    let (color0, color1) = match color_levels.as_deref_mut() {
        Some([c0, c1, ..]) => (
            row_runs(c0, bands, band, w * c2),
            row_runs(c1, bands, band / 2, w1 * c2),
        ),
        Some([c0]) => (
            row_runs(c0, bands, band, w * c2),
            row_runs(&mut [][..], bands, band / 2, w1 * c2),
        ),
        _ => (
            row_runs(&mut [][..], bands, band, w * c2),
            row_runs(&mut [][..], bands, band / 2, w1 * c2),
        ),
    };
    let hits = level0
        .par_chunks_mut(band * w * b2)
        .zip(zero0.par_chunks_mut(band * w))
        .zip(level1)
        .zip(zero1)
        .zip(color0)
        .zip(color1)
        .enumerate()
        .map(
            |(band_index, (((((chunk, zero0), level1), zero1), color0), color1))| {
                let y0 = (band_index * band) as u32;
                let pixels = chunk.len() / b2;
                let y1 = y0 + (pixels / w) as u32;
                let mut counts = vec![0u32; b2];
                let mut sums = vec![0.0f32; if albedo.is_some() { c2 } else { 0 }];
                let mut sample_bins = vec![0u32; (spp * spp) as usize];
                let (mut hits, mut seen) = (0u64, 0usize);
                let mut pixel = |x: u32, y: u32, samples: &[[f32; 2]], ids: &[u32]| {
                    let p = (y - y0) as usize * w + x as usize;
                    let at = p * b2;
                    seen += 1;
                    if samples.is_empty() {
                        // Most pixels of a sparse view: no bins to count, and
                        // mostly zeros already.
                        if !zero0[p] {
                            chunk[at..at + b2].fill(0.0);
                            if albedo.is_some() {
                                color0[p * c2..(p + 1) * c2].fill(0.0);
                            }
                            zero0[p] = true;
                        }
                        return;
                    }
                    zero0[p] = false;
                    let sample_bins = &mut sample_bins[..samples.len()];
                    bins.bin_planes(samples, sample_bins);
                    counts.fill(0);
                    for &b in sample_bins.iter() {
                        counts[b as usize] += 1;
                    }
                    hits += samples.len() as u64;
                    for (dst, &c) in chunk[at..at + b2].iter_mut().zip(&counts) {
                        *dst = c as f32 / s2;
                    }
                    if let Some(albedo) = albedo {
                        // Premultiplied: each sample's albedo in its bin, over S².
                        sums.fill(0.0);
                        for (&b, &id) in sample_bins.iter().zip(ids) {
                            let a = albedo[id as usize];
                            for (c, v) in a.iter().enumerate() {
                                sums[c * b2 + b as usize] += v;
                            }
                        }
                        for (dst, &v) in color0[p * c2..(p + 1) * c2].iter_mut().zip(&sums) {
                            *dst = v / s2;
                        }
                    }
                };
                if albedo.is_some() {
                    sampler.view_samples(y0..y1, &mut pixel);
                } else {
                    sampler.view_normals(y0..y1, &mut |x, y, s| pixel(x, y, s, &[]));
                }
                // A skipped pixel would keep an earlier view's values.
                assert_eq!(seen, pixels, "the sampler hands every pixel once");
                // Level 1: a pixel over four empty ones is zero (and mostly was).
                for q in 0..zero1.len() {
                    let p = q / w1 * 2 * w + q % w1 * 2;
                    let out = &mut level1[q * b2..(q + 1) * b2];
                    let colored = albedo.is_some();
                    if zero0[p] & zero0[p + 1] & zero0[p + w] & zero0[p + w + 1] {
                        if !zero1[q] {
                            out.fill(0.0);
                            if colored {
                                color1[q * c2..(q + 1) * c2].fill(0.0);
                            }
                            zero1[q] = true;
                        }
                        continue;
                    }
                    let px = |p: usize| &chunk[p * b2..(p + 1) * b2];
                    mean4(px(p), px(p + 1), px(p + w), px(p + w + 1), out);
                    if colored {
                        let cx = |p: usize| &color0[p * c2..(p + 1) * c2];
                        let out = &mut color1[q * c2..(q + 1) * c2];
                        mean4(cx(p), cx(p + 1), cx(p + w), cx(p + w + 1), out);
                    }
                    zero1[q] = false;
                }
                hits
            },
        )
        .sum();
    for l in 2..levels.len() {
        let (fw, fh) = sizes[l - 1];
        let (fine, coarse) = levels.split_at_mut(l);
        downsample_rect_into(&fine[l - 1], fw as usize, fh as usize, b2, &mut coarse[0]);
        if let Some(cl) = color_levels.as_deref_mut() {
            let (fine, coarse) = cl.split_at_mut(l);
            downsample_rect_into(&fine[l - 1], fw as usize, fh as usize, c2, &mut coarse[0]);
        }
    }
    hits
}

/// The colour half of a coloured view: each particle's linear albedo (by
/// particle index) and the `[H_l, W_l, 3, B²]` levels the premultiplied
/// per-bin sums go to (docs/design.md §3.9).
pub(crate) struct ColorLevels<'a> {
    pub albedo: &'a [[f32; 3]],
    pub levels: &'a mut [Vec<f32>],
}

/// One mip step of a `[w, w, B², …]` slice: pixel `(x, y)` of the result is
/// `((a + b) + (c + d)) · 0.25` of the pixels `a = (2x, 2y)`, `b = (2x+1, 2y)`,
/// `c = (2x, 2y+1)`, `d = (2x+1, 2y+1)`, bin by bin, in f32. An odd side drops
/// its last row and column. A side below 2 is copied.
pub fn downsample_ndf(src: &[f32], w: usize, b2: usize) -> Vec<f32> {
    if w < 2 {
        return src.to_vec();
    }
    let mut dst = vec![0.0f32; (w / 2).pow(2) * b2];
    downsample_ndf_into(src, w, b2, &mut dst);
    dst
}

/// [`downsample_ndf`] into `dst` (`⌊w/2⌋²·B²` long, every element written).
/// Each output element is a pure function of four inputs, so any split into
/// rows gives the same bits.
///
/// # Panics
/// If `w < 2` or a length does not match.
pub fn downsample_ndf_into(src: &[f32], w: usize, b2: usize, dst: &mut [f32]) {
    downsample_rect_into(src, w, w, b2, dst)
}

/// [`downsample_ndf_into`] of a `[h, w, B²]` slice into `⌊h/2⌋·⌊w/2⌋·B²`.
///
/// # Panics
/// If a side is below 2 or a length does not match.
pub fn downsample_rect_into(src: &[f32], w: usize, h: usize, b2: usize, dst: &mut [f32]) {
    let w2 = w / 2;
    let row = w * b2;
    assert!(w >= 2 && h >= 2 && src.len() == h * row && dst.len() == (h / 2) * w2 * b2);
    dst.par_chunks_mut(w2 * b2)
        .zip(src.par_chunks_exact(2 * row))
        .for_each(|(out, pair)| {
            let (top, bottom) = pair.split_at(row);
            downsample_row(top, bottom, b2, out);
        });
}

/// One row of [`downsample_ndf`]: `out` (`⌊w/2⌋·B²`) from the rows `top`
/// and `bottom` (`w·B²` each) above it.
fn downsample_row(top: &[f32], bottom: &[f32], b2: usize, out: &mut [f32]) {
    // `chunks_exact(2·B²)` leaves out an odd side's last column.
    for ((o, t), b) in out
        .chunks_exact_mut(b2)
        .zip(top.chunks_exact(2 * b2))
        .zip(bottom.chunks_exact(2 * b2))
    {
        let (a, bb) = t.split_at(b2);
        let (c, d) = b.split_at(b2);
        mean4(a, bb, c, d, o);
    }
}

/// One pixel of [`downsample_ndf`] from its four (`a b` above `c d`).
#[inline]
fn mean4(a: &[f32], b: &[f32], c: &[f32], d: &[f32], out: &mut [f32]) {
    for ((((o, a), b), c), d) in out.iter_mut().zip(a).zip(b).zip(c).zip(d) {
        *o = ((a + b) + (c + d)) * 0.25;
    }
}

/// What [`bake_views`] hands every view to: `(view index, its f32 slice of
/// every tensor in file order: each level's counts, finest first, then with
/// colour each level's colour sums)`; for a sparse bake level 0 only (its
/// counts, then its colour sums). Runs on a thread of its own.
pub type ViewConsumer<'a> = dyn FnMut(usize, &[&[f32]]) -> Result<()> + Send + 'a;

/// Where the per-view loop takes a view's samples from.
pub enum ViewSource<'a> {
    /// Sampled here, from a scene of the whole dataset.
    Scene(Sampler<'a>),
    /// Sampled elsewhere (another process of a distributed bake).
    Hits(ViewHits),
}

impl ViewSamples for ViewSource<'_> {
    fn camera(&self) -> &Camera {
        match self {
            ViewSource::Scene(s) => ViewSamples::camera(s),
            ViewSource::Hits(h) => ViewSamples::camera(h),
        }
    }
    fn spp(&self) -> u32 {
        match self {
            ViewSource::Scene(s) => ViewSamples::spp(s),
            ViewSource::Hits(h) => ViewSamples::spp(h),
        }
    }
    fn band_pixels(&self) -> u32 {
        match self {
            ViewSource::Scene(s) => ViewSamples::band_pixels(s),
            ViewSource::Hits(h) => ViewSamples::band_pixels(h),
        }
    }
    fn view_normals(&self, rows: std::ops::Range<u32>, sink: &mut NormalSink<'_>) {
        match self {
            ViewSource::Scene(s) => ViewSamples::view_normals(s, rows, sink),
            ViewSource::Hits(h) => ViewSamples::view_normals(h, rows, sink),
        }
    }
    fn view_samples(&self, rows: std::ops::Range<u32>, sink: &mut SampleSink<'_>) {
        match self {
            ViewSource::Scene(s) => ViewSamples::view_samples(s, rows, sink),
            ViewSource::Hits(h) => ViewSamples::view_samples(h, rows, sink),
        }
    }
}

/// What [`bake_views_from`] asks for each view `k`, in order, on the
/// caller's thread or a rayon worker: the view's samples, prepared while
/// view `k - 1` is binned.
pub type ViewPreparer<'a, 's> = dyn Fn(usize) -> Result<ViewSource<'s>> + Sync + 'a;

/// The per-view loop of every bake, for the file ([`bake`]) and for
/// compute-only consumers (benchmarks): samples, bins and mip-maps each view
/// of `params` over `scene` (framed by `scene.frame()`) in file order, and
/// hands it to `consume` on a second thread while the next view is computed
/// on this one (in the caller's rayon pool). Two sets of level buffers are
/// recycled between the threads, so memory is
/// [`BakeParams::peak_slice_bytes`] whatever `V`. After view `k` is consumed,
/// `progress(k + 1, V²)` is called on this thread, in order.
///
/// Returns the number of hits. The first error of `consume` stops the bake
/// (no later view is handed over) and is returned.
pub fn bake_views(
    scene: &Scene,
    params: &BakeParams,
    albedo: Option<&[[f32; 3]]>,
    consume: &mut ViewConsumer<'_>,
    progress: &dyn Fn(usize, usize),
) -> Result<u64> {
    if params.color != albedo.is_some() || albedo.is_some_and(|a| a.len() != scene.len()) {
        return Err(NdfError::Params(
            "colour needs one albedo per particle of the scene, and only with `color`".into(),
        ));
    }
    bake_views_from(
        params,
        albedo,
        &scene_views(scene, params),
        consume,
        progress,
    )
}

/// The views of `params` sampled from `scene` (framed by `scene.frame()`):
/// the [`ViewPreparer`] of a one-process bake.
pub fn scene_views<'s>(
    scene: &'s Scene,
    params: &BakeParams,
) -> impl Fn(usize) -> Result<ViewSource<'s>> + Sync + 's {
    let directions = ViewGrid::new(params.views, params.hemisphere).directions();
    let (frame, res, spp) = (scene.frame(), params.res, params.spp);
    move |k| {
        let cam = view_camera(frame, directions[k], res);
        Ok(ViewSource::Scene(scene.sampler(&cam, spp)))
    }
}

/// [`bake_views`] of views from anywhere: `prepare(k)` gives view `k`'s
/// samples (its camera must be [`view_camera`] of the view's direction).
/// `albedo` (by particle index) colours the [`ViewSource::Scene`] views; a
/// [`ViewSource::Hits`] view carries its own.
pub fn bake_views_from(
    params: &BakeParams,
    albedo: Option<&[[f32; 3]]>,
    prepare: &ViewPreparer<'_, '_>,
    consume: &mut ViewConsumer<'_>,
    progress: &dyn Fn(usize, usize),
) -> Result<u64> {
    params.validate()?;
    let bins = NormalBins::new(params.mapping, params.bins);
    let total = (params.views as usize).pow(2);
    let b2 = bins.len();
    // Where the f32 mean chain could round, the levels are rewritten as
    // count / (S²·4^l), the value both representations hold.
    let sizes = level_sizes(params.res, params.res);
    // A sparse file stores level 0 only (its mips are sums of it), so its
    // bake computes no others.
    let kept = match params.repr {
        Repr::Dense => sizes.len(),
        Repr::Sparse => 1,
    };
    type Levels = ViewSlices;
    std::thread::scope(|scope| {
        // Filled views go to the consumer; consumed ones come back with its verdict.
        let (filled, to_consume) = mpsc::sync_channel::<(usize, Levels)>(1);
        let (consumed, back) = mpsc::channel::<(Levels, Result<()>)>();
        let consumer = scope.spawn(move || {
            for (k, levels) in to_consume {
                // Counts of every level, then their colour sums (file order).
                let slices: Vec<&[f32]> = levels
                    .levels
                    .iter()
                    .chain(&levels.color)
                    .map(Vec::as_slice)
                    .collect();
                let result = consume(k, &slices);
                drop(slices);
                let failed = result.is_err();
                if consumed.send((levels, result)).is_err() || failed {
                    break;
                }
            }
        });
        // The consumer only hangs up early after an error it has sent, or
        // a panic that the join below re-raises.
        let hung_up = || NdfError::Params("the view consumer stopped".into());
        let take_back = |free: &mut Vec<Levels>, done: &mut usize| -> Result<()> {
            let (levels, result) = back.recv().map_err(|_| hung_up())?;
            result?;
            free.push(levels);
            *done += 1;
            progress(*done, total);
            Ok(())
        };
        let mut hits = 0;
        let mut run = || -> Result<()> {
            let mut free = Vec::with_capacity(BUFFER_SETS);
            let mut done = 0;
            let mut next = (total > 0).then(|| prepare(0));
            for k in 0..total {
                if free.is_empty() {
                    if k < BUFFER_SETS {
                        let set = ViewSlices::new(&sizes[..kept], b2);
                        free.push(if params.color { set.with_color() } else { set });
                    } else {
                        take_back(&mut free, &mut done)?;
                    }
                }
                let mut set = free.pop().expect("a free set");
                let source = next.take().expect("prepared")?;
                let view_albedo = view_albedo(params.color, albedo, &source)?;
                let ViewSlices {
                    levels,
                    zero,
                    color,
                } = &mut set;
                let color = view_albedo.map(|albedo| ColorLevels {
                    albedo,
                    levels: color,
                });
                let (h, prepared) = rayon::join(
                    || bake_sampled(&source, &bins, levels, zero, color),
                    || (k + 1 < total).then(|| prepare(k + 1)),
                );
                (hits, next) = (hits + h, prepared);
                canonical_mips(&mut set.levels, &sizes, params.spp, b2);
                if filled.send((k, set)).is_err() {
                    // Gone after an error: collect it.
                    loop {
                        take_back(&mut free, &mut done)?;
                    }
                }
            }
            while done < total {
                take_back(&mut free, &mut done)?;
            }
            Ok(())
        };
        let result = run();
        drop(filled);
        if let Err(panic) = consumer.join() {
            std::panic::resume_unwind(panic);
        }
        result.map(|()| hits)
    })
}

/// The albedos a view's sample ids index: `albedo` for a scene's view, a
/// view's own for hits from elsewhere; none without colour.
fn view_albedo<'a>(
    color: bool,
    albedo: Option<&'a [[f32; 3]]>,
    source: &'a ViewSource<'_>,
) -> Result<Option<&'a [[f32; 3]]>> {
    Ok(match source {
        _ if !color => None,
        ViewSource::Scene(_) => Some(albedo.ok_or_else(|| {
            NdfError::Params("a coloured bake of a scene needs its albedos".into())
        })?),
        ViewSource::Hits(h) if h.albedo().len() == h.normals().len() => Some(h.albedo()),
        ViewSource::Hits(_) => {
            return Err(NdfError::Params(
                "a coloured bake needs an albedo for every hit".into(),
            ))
        }
    })
}

/// What an imposter file records of the dataset it was baked from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DatasetInfo {
    pub particles: u64,
    /// [`ParticleSet::checksum`] of the whole set.
    pub checksum: u64,
    /// The framing sphere of every view.
    pub frame: BoundingSphere,
}

impl DatasetInfo {
    /// Of a whole set in memory.
    pub fn of(set: &ParticleSet) -> DatasetInfo {
        DatasetInfo {
            particles: set.len() as u64,
            checksum: set.checksum(),
            frame: set.bounding_sphere(),
        }
    }
}

/// What [`bake_to_file`] did: hits counted and the file's size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FileBake {
    pub hits: u64,
    pub file_bytes: u64,
}

/// The file half of every bake: writes the views `prepare` gives (see
/// [`bake_views_from`]) of `dataset` into the imposter file `out`, as
/// `out.partial` renamed when complete, each view written while the next
/// is computed. Once `stop` is set it stops with
/// [`NdfError::Interrupted`] before the next view is written; any failure
/// removes the partial file.
pub fn bake_to_file(
    dataset: &DatasetInfo,
    params: &BakeParams,
    out: &Path,
    albedo: Option<&[[f32; 3]]>,
    prepare: &ViewPreparer<'_, '_>,
    progress: &dyn Fn(usize, usize),
    stop: &AtomicBool,
) -> Result<FileBake> {
    params.validate()?;
    let bins = NormalBins::new(params.mapping, params.bins);
    let meta = header::encode(dataset, params, &bins);
    let mut writer = ImposterSink::create(out, meta, params)?;
    let mut write = |k: usize, tensors: &[&[f32]]| {
        if stop.load(Ordering::Relaxed) {
            return Err(NdfError::Interrupted);
        }
        writer.write_view(k, tensors)
    };
    let hits = match bake_views_from(params, albedo, prepare, &mut write, progress) {
        Ok(hits) => hits,
        Err(e) => {
            writer.abandon();
            return Err(e);
        }
    };
    writer.finish()?;
    let file_bytes = std::fs::metadata(out)
        .map_err(|e| NdfError::io(out, e))?
        .len();
    Ok(FileBake { hits, file_bytes })
}

/// Bakes `set` into the imposter file `out` (written as `out.partial`, renamed
/// when complete): [`bake_views`] with a consumer that writes each view's
/// slices of every level while the next view is computed. A failure leaves
/// no file behind.
/// The set must be valid (as every reader returns it) and non-empty.
pub fn bake(
    set: &ParticleSet,
    params: &BakeParams,
    out: &Path,
    progress: &dyn Fn(usize, usize),
) -> Result<BakeSummary> {
    bake_interruptible(set, params, out, progress, &AtomicBool::new(false))
}

/// [`bake`] that stops with [`NdfError::Interrupted`], removing the partial
/// file, before it writes the next view once `stop` is set (from a signal
/// handler, say): a long bake that is cancelled leaves nothing behind.
pub fn bake_interruptible(
    set: &ParticleSet,
    params: &BakeParams,
    out: &Path,
    progress: &dyn Fn(usize, usize),
    stop: &AtomicBool,
) -> Result<BakeSummary> {
    params.validate()?;
    if set.is_empty() {
        return Err(NdfError::Params("the particle set is empty".into()));
    }
    let start = Instant::now();
    let dataset = DatasetInfo::of(set);
    let scene = Scene::with_frame(set, dataset.frame);
    let albedo = params.color.then(|| set.albedos());
    let file = bake_to_file(
        &dataset,
        params,
        out,
        albedo.as_deref(),
        &scene_views(&scene, params),
        progress,
        stop,
    )?;
    Ok(BakeSummary::new(
        out,
        params,
        file,
        scene.memory_bytes() as u64,
        start,
    ))
}
