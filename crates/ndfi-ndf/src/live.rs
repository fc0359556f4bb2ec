//! The live NDF (docs/design.md §3.8): the NDF of exactly one camera, any
//! direction, up, zoom, pan, size, orthographic or perspective, held in
//! memory with its own mip chain and shaded like a baked view.
//!
//! It is sampled by the bake's own loop (the film's `bake_sampled`:
//! the same sample positions, winner rule, bins and mip means), so at a
//! baked view's camera it equals that view's slices of the file bit for bit.
//!
//! Perspective: every sample's normal is binned in the basis of its pixel
//! block ([`PERSPECTIVE_BLOCK`]² pixels, seen along the ray through the
//! block's centre), and each block is shaded with that basis and viewing
//! direction. A normal visible to its own ray may face slightly away from
//! the camera's central direction; in the block's basis it is at most the
//! block's angular radius behind the rim, so it falls in a rim bin.
//!
//! Progressive: [`LiveNdf::refine`] samples the nested rounds of
//! [`Strata::rounds`]; after each round the NDF is exactly the histogram of
//! that round's samples, which include every sample taken before, and after
//! the last it is the one-shot NDF at `S`, bit for bit.

use ndfi_math::{Image, NormalBins, NormalMapping, Vec3};
use ndfi_raycast::{
    Camera, ColorSource, Hit, Occlusion, Sampler, Scene, SceneAo, Strata, ViewBasis,
};
use ndfi_shade::{
    bin_radiance, bin_radiance_parts, shade_blocks_into, shade_colored_blocks_into, BinRadiance,
    Brdf, Lighting,
};
use rayon::prelude::*;

use std::sync::Arc;

use crate::film::{
    bake_sampled, ChannelValues, NormalSink, OccludedSink, SampleSink, ViewSamples, ViewSlices,
};
use crate::layout::{level_sizes, Channel};
use crate::mip::canonical_mips;
use crate::render::{accumulate_resampled, levels_for, MipChoice, OccludedRadiance, OccludedSums};

/// Pixels per side of a perspective block: its normals share one binning
/// basis and one viewing direction. 8 keeps a block's angular size a few
/// tenths of a degree at common fields of view (40° over 512 px: 0.6°)
/// and the per-block radiance table small (4096 blocks at 512²).
pub const PERSPECTIVE_BLOCK: u32 = 8;

/// What a live NDF bins, and how finely.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveParams {
    /// Normal bins per side `B`.
    pub bins: u32,
    /// Samples per pixel side `S` once converged.
    pub spp: u32,
    pub mapping: NormalMapping,
}

impl Default for LiveParams {
    /// The bake's defaults: B 8, S 4, equal-area bins.
    fn default() -> Self {
        let b = crate::BakeParams::default();
        LiveParams {
            bins: b.bins,
            spp: b.spp,
            mapping: b.mapping,
        }
    }
}

/// The NDF of one camera, with its mip chain; see the module docs.
pub struct LiveNdf {
    cam: Camera,
    params: LiveParams,
    bins: NormalBins,
    slices: ViewSlices,
    /// `(width, height)` of every level, finest first.
    sizes: Vec<(u32, u32)>,
    /// Rounds of [`Strata::rounds`] and how many are sampled.
    rounds: Vec<Strata>,
    done: usize,
    hits: u64,
    /// Perspective: the basis of every block, row-major.
    blocks: Option<Blocks>,
    /// Colour: every particle's linear albedo; the `[H_l, W_l, 3, B²]`
    /// premultiplied sums of each level are the film's albedo channel, as
    /// in a bake.
    albedo: Option<Arc<[[f32; 3]]>>,
    /// The colour every particle shares, multiplied in at shading (white
    /// with per-particle colours, whose sums hold them).
    tint: [f32; 3],
    /// Ambient occlusion (docs/design.md §4.10): each sample's `A`, summed
    /// per bin as the film's occlusion channels.
    ao: Option<SceneAo>,
}

/// The per-block bases of a perspective live NDF.
struct Blocks {
    across: usize,
    bases: Vec<ViewBasis>,
}

impl Blocks {
    fn new(cam: &Camera) -> Blocks {
        let (w, h) = (cam.width(), cam.height());
        let (across, down) = (w.div_ceil(PERSPECTIVE_BLOCK), h.div_ceil(PERSPECTIVE_BLOCK));
        let up = cam.basis().up;
        let bases = (0..down)
            .flat_map(|by| (0..across).map(move |bx| (bx, by)))
            .map(|(bx, by)| {
                // The centre of the block's pixels (a clipped block's own centre).
                let centre = |b: u32, n: u32| {
                    let (lo, hi) = (b * PERSPECTIVE_BLOCK, ((b + 1) * PERSPECTIVE_BLOCK).min(n));
                    (lo + hi) as f64 / 2.0
                };
                let d = cam.ray(centre(bx, w), centre(by, h)).dir;
                let omega = -Vec3::new(d[0] as f64, d[1] as f64, d[2] as f64);
                ViewBasis::from_direction(omega.normalize(), up)
            })
            .collect();
        Blocks {
            across: across as usize,
            bases,
        }
    }

    fn of(&self, x: u32, y: u32) -> &ViewBasis {
        let (bx, by) = (
            (x / PERSPECTIVE_BLOCK) as usize,
            (y / PERSPECTIVE_BLOCK) as usize,
        );
        &self.bases[by * self.across + bx]
    }
}

/// A perspective sampler whose normals are expressed in their block's basis.
struct BlockNormals<'a, 's> {
    sampler: &'a Sampler<'s>,
    blocks: &'a Blocks,
}

impl ViewSamples for BlockNormals<'_, '_> {
    fn camera(&self) -> &Camera {
        self.sampler.camera()
    }
    fn spp(&self) -> u32 {
        self.sampler.spp()
    }
    fn band_pixels(&self) -> u32 {
        self.sampler.band_pixels()
    }
    fn view_normals(&self, rows: std::ops::Range<u32>, sink: &mut NormalSink<'_>) {
        self.view_samples(rows, &mut |x, y, n, _| sink(x, y, n))
    }
    /// Each sample's occlusion at its hit's exact world normal, as the
    /// perspective ground truth evaluates it (the view normal in the
    /// block's basis can lie just behind its horizon).
    fn view_samples_occluded(
        &self,
        rows: std::ops::Range<u32>,
        ao: &Occlusion<'_>,
        sink: &mut OccludedSink<'_>,
    ) {
        self.samples(rows, Some(ao), sink)
    }
    fn view_samples(&self, rows: std::ops::Range<u32>, sink: &mut SampleSink<'_>) {
        self.samples(rows, None, &mut |x, y, n, k, _| sink(x, y, n, k))
    }
}

impl BlockNormals<'_, '_> {
    /// Each pixel's hits as block-basis view normals and particle indices,
    /// with their occlusions under `ao` (none without).
    fn samples(
        &self,
        rows: std::ops::Range<u32>,
        ao: Option<&Occlusion<'_>>,
        sink: &mut OccludedSink<'_>,
    ) {
        let n = (self.spp() * self.spp()) as usize;
        let (mut normals, mut ids) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut a = Vec::with_capacity(n);
        self.sampler
            .trace_rows(rows, &mut |x, y, hits: &[Option<Hit>]| {
                let basis = self.blocks.of(x, y);
                normals.clear();
                ids.clear();
                a.clear();
                for h in hits.iter().flatten() {
                    let n = basis.to_view(h.normal);
                    normals.push([n.x as f32, n.y as f32]);
                    ids.push(h.particle);
                    if let Some(ao) = ao {
                        a.push(ao.at(h.particle, h.normal));
                    }
                }
                sink(x, y, &normals, &ids, &a);
            })
    }
}

impl LiveNdf {
    /// An unsampled live NDF of `cam` (all zeros: no coverage); call
    /// [`Self::refine`] or use [`Self::sample`].
    ///
    /// # Panics
    /// If `params.bins` or `params.spp` is 0 or the bins are too many (the
    /// CLI checks its options first).
    pub fn new(cam: &Camera, params: &LiveParams) -> LiveNdf {
        Self::with_bins(cam, params, NormalBins::new(params.mapping, params.bins))
    }

    /// [`Self::new`] with the bins already made (equal-area bins take a few
    /// milliseconds to build: a new size of the same binning keeps them).
    fn with_bins(cam: &Camera, params: &LiveParams, bins: NormalBins) -> LiveNdf {
        assert!(params.spp >= 1, "at least one sample per side");
        let sizes = Self::sizes_for(cam);
        LiveNdf {
            cam: *cam,
            params: *params,
            slices: ViewSlices::new(&sizes, bins.len(), &[]),
            bins,
            sizes,
            rounds: Strata::rounds(params.spp),
            done: 0,
            hits: 0,
            blocks: matches!(cam, Camera::Perspective(_)).then(|| Blocks::new(cam)),
            albedo: None,
            tint: [1.0; 3],
            ao: None,
        }
    }

    /// The film's channels for this NDF's colour and occlusion, in file
    /// order (the bake's rule, [`crate::BakeParams::channels`]).
    fn channels(&self) -> Vec<Channel> {
        Channel::carried(self.albedo.is_some(), self.ao.is_some())
    }

    /// New, unsampled slices for the channels asked for.
    fn reset_channels(&mut self) {
        self.slices = ViewSlices::new(&self.sizes, self.bins.len(), &self.channels());
        self.done = 0;
    }

    /// This NDF with ambient occlusion `ao` of the scene it samples (or
    /// without, `None`): per bin the sum of its samples' occlusion beside
    /// the count, and occlusion × albedo with colour; shading weighs the
    /// ambient and environment light by them. Unsampled.
    pub fn with_occlusion(mut self, ao: Option<SceneAo>) -> LiveNdf {
        self.ao = ao;
        self.reset_channels();
        self
    }

    /// The occlusion this NDF carries.
    pub fn occlusion(&self) -> Option<&SceneAo> {
        self.ao.as_ref()
    }

    /// This NDF with colour (docs/design.md §3.9): per bin, the sum of the
    /// linear albedos of its samples over the samples taken, beside the
    /// counts; `albedo[i]` is particle `i`'s (the scene's set's order).
    /// Shading then tints each bin's diffuse part by its colour and keeps
    /// highlights white. Unsampled (call [`Self::refine`]).
    pub fn with_albedo(mut self, albedo: Arc<[[f32; 3]]>) -> LiveNdf {
        self.albedo = Some(albedo);
        self.tint = [1.0; 3];
        self.reset_channels();
        self
    }

    /// This NDF tinted by `tint`, the one colour every particle has: it
    /// multiplies each bin's diffuse part at shading, as the ground truth
    /// tints every hit, at no cost to the sampling (docs/design.md §3.9).
    /// Samples taken stay valid, unless the NDF carried per-particle
    /// colours: their sums are dropped (unsampled), as one colour replaces
    /// them.
    pub fn with_tint(mut self, tint: [f32; 3]) -> LiveNdf {
        if self.albedo.take().is_some() {
            self.reset_channels();
        }
        self.tint = tint;
        self
    }

    /// The NDF `colors` asks for: per-bin albedo sums for colours that vary,
    /// a tint for one colour, neither for white ([`ColorSource::of`]).
    /// Unsampled.
    pub fn colored(self, colors: &ColorSource<'_>) -> LiveNdf {
        match colors {
            ColorSource::Particles(set) => self.with_albedo(set.albedos().into()),
            ColorSource::Uniform(c) => self.with_tint(*c),
            ColorSource::White => self,
        }
    }

    /// The tint multiplied in at shading.
    pub fn tint(&self) -> [f32; 3] {
        self.tint
    }

    /// Whether this NDF carries colour.
    pub fn is_colored(&self) -> bool {
        self.albedo.is_some()
    }

    /// Level `l`'s colour sums, `[H_l, W_l, 3, B²]` row-major (channel-major
    /// within a pixel); `None` without colour.
    pub fn level_color(&self, l: usize) -> Option<&[f32]> {
        self.level_channel(Channel::Albedo, l)
    }

    /// Level `l`'s sums of `channel` (`[H_l, W_l, width, B²]`), if carried.
    pub fn level_channel(&self, channel: Channel, l: usize) -> Option<&[f32]> {
        self.slices.channel(channel)?.get(l).map(Vec::as_slice)
    }

    /// `(width, height)` of the levels a live NDF of `cam` keeps.
    fn sizes_for(cam: &Camera) -> Vec<(u32, u32)> {
        let sizes = level_sizes(cam.width(), cam.height());
        match cam {
            // A level coarser than a block would mix blocks' bases.
            Camera::Perspective(_) => {
                let keep = (PERSPECTIVE_BLOCK.trailing_zeros() + 1) as usize;
                sizes.into_iter().take(keep).collect()
            }
            Camera::Ortho(_) => sizes,
        }
    }

    /// Bytes [`LiveNdf::new`] would allocate for `cam` (levels and
    /// known-zero maps), saturating: callers refuse sizes above their limit
    /// before allocating ([`crate::MAX_SLICE_BYTES`] for the CLI).
    pub fn bytes_for(cam: &Camera, params: &LiveParams, colored: bool, occluded: bool) -> u64 {
        // Four bytes a bin for the count and for each value a channel sums.
        let widths: usize = Channel::carried(colored, occluded)
            .iter()
            .map(|c| c.width())
            .sum();
        let per_bin = 4 * (1 + widths as u64);
        let b2 = (params.bins as u64).saturating_mul(params.bins as u64);
        let sizes = Self::sizes_for(cam);
        let (w, h) = (sizes[0].0 as u64, sizes[0].1 as u64);
        sizes
            .iter()
            .map(|&(lw, lh)| {
                (lw as u64 * lh as u64)
                    .saturating_mul(b2)
                    .saturating_mul(per_bin)
            })
            .fold(w * h + (w / 2) * (h / 2), u64::saturating_add)
    }

    /// The converged live NDF of `scene` seen by `cam`, coloured as
    /// `colors` says (built from the scene's set: [`Self::colored`]): what
    /// `ndfi render --method ndf` and the Python package draw. Refuses a
    /// size above [`crate::MAX_SLICE_BYTES`] before allocating.
    pub fn of_scene(
        scene: &Scene,
        cam: &Camera,
        params: &LiveParams,
        colors: &ColorSource<'_>,
        ao: Option<&SceneAo>,
    ) -> crate::Result<LiveNdf> {
        let colored = matches!(colors, ColorSource::Particles(_));
        let bytes = Self::bytes_for(cam, params, colored, ao.is_some());
        if bytes > crate::MAX_SLICE_BYTES {
            return Err(crate::NdfError::Params(format!(
                "a {}×{} live NDF with {}×{} bins needs {:.1} GiB, above the limit of {} GiB: \
                 lower the resolution or the bins",
                cam.width(),
                cam.height(),
                params.bins,
                params.bins,
                bytes as f64 / (1u64 << 30) as f64,
                crate::MAX_SLICE_BYTES >> 30
            )));
        }
        let mut live = LiveNdf::new(cam, params)
            .colored(colors)
            .with_occlusion(ao.cloned());
        live.converge(scene);
        Ok(live)
    }

    /// Points this live NDF at another camera, unsampled, keeping its
    /// buffers when their sizes allow (an orbit: no allocation, and no page
    /// faults on memory the first round writes anyway). Every element is
    /// written again by the first round, so nothing of the old view stays.
    pub fn retarget(&mut self, cam: &Camera) {
        let sizes = Self::sizes_for(cam);
        if sizes != self.sizes {
            // New buffers; the bins, the albedos, the tint and the
            // occlusion stay.
            let mut fresh = LiveNdf::with_bins(cam, &self.params, self.bins.clone());
            fresh.albedo = self.albedo.take();
            fresh.tint = self.tint;
            fresh.ao = self.ao.take();
            fresh.reset_channels();
            *self = fresh;
            return;
        }
        self.cam = *cam;
        self.done = 0;
        self.hits = 0;
        self.blocks = matches!(cam, Camera::Perspective(_)).then(|| Blocks::new(cam));
    }

    /// The converged live NDF of `cam` in one pass over every stratum.
    pub fn sample(scene: &Scene, cam: &Camera, params: &LiveParams) -> LiveNdf {
        let mut live = LiveNdf::new(cam, params);
        live.converge(scene);
        live
    }

    /// Samples the last round at once (every stratum, one pass), whatever
    /// was sampled before.
    pub fn converge(&mut self, scene: &Scene) {
        self.sample_round(scene, self.rounds.len() - 1);
    }

    /// Whether this NDF can be shaded for `cam` with `params`: the same view
    /// (direction, up, zoom, pan, projection) at a size no larger and of the
    /// same aspect, so its mips cover the footprint (zooming out).
    pub fn serves(&self, cam: &Camera, params: &LiveParams) -> bool {
        let (cw, ch) = (self.cam.width(), self.cam.height());
        let (w, h) = (cam.width(), cam.height());
        self.params == *params
            && cam.with_resolution(cw, ch) == self.cam
            && w <= cw
            && h <= ch
            && w as u64 * ch as u64 == h as u64 * cw as u64
    }

    /// Samples the next round; `false` once converged (nothing done).
    pub fn refine(&mut self, scene: &Scene) -> bool {
        if self.converged() {
            return false;
        }
        self.sample_round(scene, self.done);
        true
    }

    fn sample_round(&mut self, scene: &Scene, round: usize) {
        let sampler = scene.sampler_of(&self.cam, self.rounds[round]);
        let values = ChannelValues::of_channels(&self.channels(), self.albedo.as_deref());
        let ao = self.ao.as_ref().map(|a| a.occlusion(scene));
        let ao = ao.as_ref();
        let film = &mut self.slices;
        self.hits = match &self.blocks {
            None => bake_sampled(&sampler, &self.bins, film, &values, ao),
            Some(blocks) => bake_sampled(
                &BlockNormals {
                    sampler: &sampler,
                    blocks,
                },
                &self.bins,
                film,
                &values,
                ao,
            ),
        };
        // The same values a bake of these samples holds (see `bake_views`).
        let (w, h) = (self.cam.width(), self.cam.height());
        let spp = self.rounds[round].per_side();
        canonical_mips(&mut film.levels, &level_sizes(w, h), spp, self.bins.len());
        self.done = round + 1;
    }

    pub fn converged(&self) -> bool {
        self.done == self.rounds.len()
    }

    /// Rounds sampled so far, and in all.
    pub fn progress(&self) -> (usize, usize) {
        (self.done, self.rounds.len())
    }

    /// Samples per pixel side taken so far (0 before the first round).
    pub fn spp_taken(&self) -> u32 {
        self.done
            .checked_sub(1)
            .map_or(0, |r| self.rounds[r].per_side())
    }

    /// Samples that hit a sphere in the last round.
    pub fn hits(&self) -> u64 {
        self.hits
    }

    pub fn camera(&self) -> &Camera {
        &self.cam
    }

    pub fn params(&self) -> &LiveParams {
        &self.params
    }

    pub fn normal_bins(&self) -> &NormalBins {
        &self.bins
    }

    /// `(width, height)` of every level, finest first.
    pub fn level_sizes(&self) -> &[(u32, u32)] {
        &self.sizes
    }

    /// Level `l`: `[H_l, W_l, B²]` row-major, `NDF[p][b]` = hits in bin `b`
    /// over samples taken (level 0), each coarser level the 2×2 means of
    /// the one before.
    pub fn level(&self, l: usize) -> Option<&[f32]> {
        self.slices.levels.get(l).map(Vec::as_slice)
    }

    /// Bytes held: the levels and their known-zero maps.
    pub fn memory_bytes(&self) -> usize {
        self.slices.memory_bytes()
            + self
                .blocks
                .as_ref()
                .map_or(0, |b| b.bases.len() * std::mem::size_of::<ViewBasis>())
    }

    /// Shades level `level` at its own size.
    pub fn shade_level(&self, level: usize, brdf: &dyn Brdf, lighting: &Lighting) -> Image {
        let (w, h) = self.sizes[level];
        let mut img = Image::new(w, h, [0.0; 4]);
        self.shade_level_into(level, brdf, lighting, &mut img.pixels);
        img
    }

    fn shade_level_into(
        &self,
        level: usize,
        brdf: &dyn Brdf,
        lighting: &Lighting,
        out: &mut [[f32; 4]],
    ) {
        let (w, h) = self.sizes[level];
        // The blocks and their bases: the whole level in one block for an
        // orthographic view; a level's blocks are level 0's, less a last
        // partial row or column its rounded-down sides lose.
        let (block, bases): (u32, Vec<&ViewBasis>) = match &self.blocks {
            None => (w.max(h), vec![self.cam.basis()]),
            Some(b) => {
                let block = PERSPECTIVE_BLOCK >> level;
                let (across, down) = (w.div_ceil(block) as usize, h.div_ceil(block) as usize);
                let bases = (0..down)
                    .flat_map(|by| (0..across).map(move |bx| &b.bases[by * b.across + bx]))
                    .collect();
                (block, bases)
            }
        };
        let frame = |b: &ViewBasis| [b.right, b.up, b.omega];
        if self.ao.is_some() {
            let frames: Vec<[Vec3; 3]> = bases.iter().map(|b| frame(b)).collect();
            let rads = OccludedRadiance::new(&self.bins, &frames, brdf, lighting);
            let get = |c| self.level_channel(c, level).expect("the film's channels");
            let sums = OccludedSums {
                counts: &self.slices.levels[level],
                ao: get(Channel::Occlusion),
                albedo: self
                    .albedo
                    .as_ref()
                    .map(|_| (get(Channel::Albedo), get(Channel::OcclusionAlbedo))),
            };
            let (w, h, block) = (w as usize, h as usize, block as usize);
            rads.shade_into(&sums, self.tint, w, h, block, lighting.background, out);
            return;
        }
        // Thousands of perspective blocks: their radiances are most of a relight.
        match self.albedo {
            None => {
                let rads: Vec<BinRadiance> = bases
                    .par_iter()
                    .map(|b| bin_radiance(&self.bins, frame(b), brdf, lighting, self.tint))
                    .collect();
                shade_blocks_into(
                    &self.slices.levels[level],
                    w as usize,
                    h as usize,
                    block as usize,
                    &rads,
                    lighting.background,
                    out,
                );
            }
            Some(_) => {
                let rads: Vec<(BinRadiance, BinRadiance)> = bases
                    .par_iter()
                    .map(|b| bin_radiance_parts(&self.bins, frame(b), brdf, lighting))
                    .collect();
                let albedo = self.slices.channel(Channel::Albedo).expect("colour");
                shade_colored_blocks_into(
                    &self.slices.levels[level],
                    &albedo[level],
                    w as usize,
                    h as usize,
                    block as usize,
                    &rads,
                    lighting.background,
                    out,
                );
            }
        }
    }

    /// Shades the live NDF into `out`, whose size is the output's: levels
    /// are chosen by footprint as for a baked imposter (`out` no wider than
    /// the NDF uses its mips, wider magnifies level 0), then resampled. At
    /// the NDF's own size with [`MipChoice::Auto`] this is level 0 shaded
    /// straight into `out`.
    pub fn shade_into(
        &self,
        out: &mut Image,
        brdf: &dyn Brdf,
        lighting: &Lighting,
        mip: MipChoice,
    ) {
        let widths: Vec<u32> = self.sizes.iter().map(|s| s.0).collect();
        let levels = levels_for(&widths, out.width, mip);
        if let [(level, wl)] = levels[..] {
            if wl == 1.0 && self.sizes[level] == (out.width, out.height) {
                self.shade_level_into(level, brdf, lighting, &mut out.pixels);
                return;
            }
        }
        out.pixels.fill([0.0; 4]);
        for (level, wl) in levels {
            let img = self.shade_level(level, brdf, lighting);
            accumulate_resampled(&img, wl as f32, out);
        }
    }

    /// [`Self::shade_into`] a new image of `width × height`.
    pub fn shade(
        &self,
        width: u32,
        height: u32,
        brdf: &dyn Brdf,
        lighting: &Lighting,
        mip: MipChoice,
    ) -> Image {
        let mut out = Image::new(width, height, [0.0; 4]);
        self.shade_into(&mut out, brdf, lighting, mip);
        out
    }
}
