//! The NDF bake (docs/design.md §3): for each view, the ray caster's `S×S` samples of
//! every pixel are binned by their visible normal, then the mip chain is built
//! and the view's slices of every level are streamed to the file.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use ndfi_math::{NormalBins, Vec3, ViewGrid};
use ndfi_particles::{BoundingSphere, ParticleSet};
use ndfi_raycast::{Camera, Occlusion, Sampler, Scene, SceneAo, ViewBasis};

use crate::error::{NdfError, Result};
use crate::film::{bake_sampled, ChannelValues, NormalSink, SampleSink, ViewSamples, ViewSlices};
use crate::format::ImposterSink;
use crate::header::{self, DatasetInfo};
use crate::hits::ViewHits;
use crate::layout::{level_resolutions, level_sizes};
use crate::mip::canonical_mips;
use crate::params::{BakeParams, Repr, BUFFER_SETS, UP};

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
/// coarser level [`crate::downsample_ndf`] of the one before); returns the
/// number of hits.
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
    let mut film = ViewSlices {
        levels: levels.iter_mut().map(std::mem::take).collect(),
        // Nothing is known to be zero in the caller's levels.
        zero: [vec![false; w * h], vec![false; (w / 2) * (h / 2)]],
        channels: Vec::new(),
    };
    let hits = bake_sampled(&scene.sampler(cam, spp), bins, &mut film, &[], None);
    for (dst, src) in levels.iter_mut().zip(film.levels) {
        *dst = src;
    }
    hits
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

/// What a bake asks for each view `k`, in order, on the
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
    params.validate()?;
    if params.color != albedo.is_some() || albedo.is_some_and(|a| a.len() != scene.len()) {
        return Err(NdfError::Internal(
            "colour needs one albedo per particle of the scene, and only with `color`".into(),
        ));
    }
    let ao = params.ao.map(|p| SceneAo::new(scene, p));
    let ao = ao.as_ref().map(|a| a.occlusion(scene));
    views_from(
        params,
        albedo,
        ao.as_ref(),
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

/// [`bake_views`] of views from anywhere, of parameters already validated
/// (once a bake: each public entry checks, the chain below does not
/// again): `prepare(k)` gives view `k`'s samples (its camera must be
/// [`view_camera`] of the view's direction).
/// `albedo` (by particle index) colours the [`ViewSource::Scene`] views; a
/// [`ViewSource::Hits`] view carries its own.
fn views_from(
    params: &BakeParams,
    albedo: Option<&[[f32; 3]]>,
    ao: Option<&Occlusion<'_>>,
    prepare: &ViewPreparer<'_, '_>,
    consume: &mut ViewConsumer<'_>,
    progress: &dyn Fn(usize, usize),
) -> Result<u64> {
    if params.ao.is_some() != ao.is_some() {
        return Err(NdfError::Internal(
            "occlusion sums need the occlusion of the scene's samples, and only with `ao`".into(),
        ));
    }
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
                // Counts of every level, then each channel's (file order).
                let slices = levels.tensors();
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
        let hung_up = || NdfError::Internal("the view consumer stopped".into());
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
                        free.push(ViewSlices::new(&sizes[..kept], b2, &params.channels()));
                    } else {
                        take_back(&mut free, &mut done)?;
                    }
                }
                let mut set = free.pop().expect("a free set");
                let source = next.take().expect("prepared")?;
                let values = ChannelValues::of_channels(
                    &params.channels(),
                    view_albedo(params.color, albedo, &source)?,
                );
                if ao.is_some() && matches!(source, ViewSource::Hits(_)) {
                    return Err(NdfError::Params(
                        "ambient occlusion needs every particle in one process (a \
                         distributed bake has none)"
                            .into(),
                    ));
                }
                let (h, prepared) = rayon::join(
                    || bake_sampled(&source, &bins, &mut set, &values, ao),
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
            NdfError::Internal("a coloured bake of a scene needs its albedos".into())
        })?),
        ViewSource::Hits(h) if h.albedo().len() == h.normals().len() => Some(h.albedo()),
        ViewSource::Hits(_) => {
            return Err(NdfError::Internal(
                "a coloured bake needs an albedo for every hit".into(),
            ))
        }
    })
}

/// What [`bake_to_file`] did: hits counted and the file's size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FileBake {
    pub hits: u64,
    pub file_bytes: u64,
}

/// The file half of every bake: writes the views `prepare` gives (view
/// `k`'s samples, seen by [`view_camera`] of its direction; albedo colours
/// [`ViewSource::Scene`] views) of `dataset` into the imposter file `out`, as
/// `out.partial` renamed when complete, each view written while the next
/// is computed. Once `stop` is set it stops with
/// [`NdfError::Interrupted`] before the next view is written; any failure
/// removes the partial file.
#[allow(clippy::too_many_arguments)]
pub fn bake_to_file(
    dataset: &DatasetInfo,
    params: &BakeParams,
    out: &Path,
    albedo: Option<&[[f32; 3]]>,
    ao: Option<&Occlusion<'_>>,
    prepare: &ViewPreparer<'_, '_>,
    progress: &dyn Fn(usize, usize),
    stop: &AtomicBool,
) -> Result<FileBake> {
    params.validate()?;
    to_file_checked(dataset, params, out, albedo, ao, prepare, progress, stop)
}

/// [`bake_to_file`] of parameters already validated.
#[allow(clippy::too_many_arguments)]
fn to_file_checked(
    dataset: &DatasetInfo,
    params: &BakeParams,
    out: &Path,
    albedo: Option<&[[f32; 3]]>,
    ao: Option<&Occlusion<'_>>,
    prepare: &ViewPreparer<'_, '_>,
    progress: &dyn Fn(usize, usize),
    stop: &AtomicBool,
) -> Result<FileBake> {
    let bins = NormalBins::new(params.mapping, params.bins);
    let meta = header::encode(dataset, params, &bins);
    let mut writer = ImposterSink::create(out, meta, params)?;
    let mut write = |k: usize, tensors: &[&[f32]]| {
        if stop.load(Ordering::Relaxed) {
            return Err(NdfError::Interrupted);
        }
        writer.write_view(k, tensors)
    };
    let hits = match views_from(params, albedo, ao, prepare, &mut write, progress) {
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
    let ao = params.ao.map(|p| SceneAo::new(&scene, p));
    let ao = ao.as_ref().map(|a| a.occlusion(&scene));
    let file = to_file_checked(
        &dataset,
        params,
        out,
        albedo.as_deref(),
        ao.as_ref(),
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
