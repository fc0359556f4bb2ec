//! The sampler: one view of a [`Scene`] prepared for sampling, dispatching
//! to the orthographic whole-view splatter or the perspective tile splatter.
//! The [`Scene`] methods that make one live here, so that the scene knows
//! nothing of its samplers.

use std::ops::Range;

use crate::camera::{Camera, PerspectiveCamera};
use crate::ortho::OrthoView;
use crate::sample::Strata;
use crate::scene::{Depth, Hit, Scene};
use crate::splat;

impl Scene {
    /// THE sample loop every consumer uses (supersampled render, NDF bake).
    /// For each pixel of rows `rows` (all columns) it calls
    /// `sink(x, y, hits)` once with the pixel's `S²` first hits, `hits[k]`
    /// belonging to sample `k` of [`crate::sample_offsets`]. Pixels arrive
    /// in a fixed order; results depend only on the scene, camera, `s` and
    /// pixel, never on how callers split rows across threads.
    ///
    /// Each call prepares the view anew (for orthographic cameras a pass over
    /// every sphere): callers covering a whole view in many calls should
    /// prepare it once with [`Self::sampler`].
    pub fn trace_rows(
        &self,
        cam: &Camera,
        s: u32,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[Option<Hit>]),
    ) {
        self.sampler_for_rows(cam, s, rows.clone())
            .trace_rows(rows, sink)
    }

    /// A sampler valid for pixel rows `rows` only (it buckets only them).
    pub(crate) fn sampler_for_rows(&self, cam: &Camera, s: u32, rows: Range<u32>) -> Sampler<'_> {
        Sampler::new(self, cam, Strata::full(s), rows)
    }

    /// `cam`'s whole view at `s×s` samples a pixel, prepared for
    /// [`Sampler::trace_rows`] calls from any number of threads.
    /// Orthographic views are bucketed for the whole-view splatter here
    /// (parallel, O(spheres) time, 4 bytes per sphere and band touched);
    /// perspective views need no preparation.
    pub fn sampler<'a>(&'a self, cam: &Camera, s: u32) -> Sampler<'a> {
        self.sampler_of(cam, Strata::full(s))
    }

    /// [`Self::sampler`] taking only `strata` of each pixel's `S×S`: the
    /// same hits as the full sampler at those samples, bit for bit, handed
    /// over in the order of [`Strata::sample_index`] (row outer).
    pub fn sampler_of<'a>(&'a self, cam: &Camera, strata: Strata) -> Sampler<'a> {
        Sampler::new(self, cam, strata, 0..cam.height())
    }
}

/// One view of a [`Scene`] prepared for sampling (see [`Scene::sampler`]).
pub struct Sampler<'a> {
    scene: &'a Scene,
    cam: Camera,
    strata: Strata,
    /// Samples taken per pixel side.
    s: u32,
    view: View<'a>,
}

enum View<'a> {
    Ortho(Box<OrthoView<'a>>),
    Perspective(PerspectiveCamera),
}

impl<'a> Sampler<'a> {
    fn new(scene: &'a Scene, cam: &Camera, strata: Strata, rows: Range<u32>) -> Sampler<'a> {
        let view = match cam {
            Camera::Ortho(c) => View::Ortho(Box::new(OrthoView::new(scene, cam, c, strata, rows))),
            Camera::Perspective(p) => View::Perspective(*p),
        };
        Sampler {
            scene,
            cam: *cam,
            strata,
            s: strata.per_side(),
            view,
        }
    }

    /// [`Scene::trace_rows`] of the prepared view: the same hits, pixel for
    /// pixel, for any rows of the image (of the rows it was prepared for).
    pub fn trace_rows(&self, rows: Range<u32>, sink: &mut impl FnMut(u32, u32, &[Option<Hit>])) {
        match &self.view {
            View::Ortho(v) => v.trace_rows(rows, sink),
            View::Perspective(p) => {
                splat::splat_rows(self.scene, &self.cam, p, self.strata, rows, sink)
            }
        }
    }

    /// The view-plane normals `(n_x, n_y)` (of `Hit::view_normal`, in f32;
    /// `n_z = sqrt(1 − n_x² − n_y²)`) of [`Self::trace_rows`]'s hits, in
    /// sample order with the misses left out: the same positions and
    /// winners, for consumers such as the NDF bake that need nothing else.
    /// Orthographic views skip the rest of each hit (world normal, distance,
    /// particle).
    pub fn view_normals(&self, rows: Range<u32>, sink: &mut impl FnMut(u32, u32, &[[f32; 2]])) {
        match &self.view {
            View::Ortho(v) => v.view_normals(rows, sink),
            View::Perspective(_) => {
                let mut normals = Vec::with_capacity((self.s * self.s) as usize);
                self.trace_rows(rows, &mut |x, y, hits| {
                    normals.clear();
                    normals.extend(
                        hits.iter()
                            .flatten()
                            .map(|h| [h.view_normal.x as f32, h.view_normal.y as f32]),
                    );
                    sink(x, y, &normals);
                })
            }
        }
    }

    /// [`Self::view_normals`] with each hit's particle index (into the set
    /// the scene was built from) beside its normal, in the same order.
    pub fn view_samples(
        &self,
        rows: Range<u32>,
        sink: &mut impl FnMut(u32, u32, &[[f32; 2]], &[u32]),
    ) {
        match &self.view {
            View::Ortho(v) => v.view_samples(rows, sink),
            View::Perspective(_) => {
                let n = (self.s * self.s) as usize;
                let (mut normals, mut ids) = (Vec::with_capacity(n), Vec::with_capacity(n));
                self.trace_rows(rows, &mut |x, y, hits| {
                    normals.clear();
                    ids.clear();
                    for h in hits.iter().flatten() {
                        normals.push([h.view_normal.x as f32, h.view_normal.y as f32]);
                        ids.push(h.particle);
                    }
                    sink(x, y, &normals, &ids);
                })
            }
        }
    }

    /// Every sample of the pixels of rows `rows` that hold a hit, misses
    /// included: `S²` [`Depth`]s a pixel in sample order, the same winners
    /// and normals as [`Self::view_samples`]; a pixel without a hit gets an
    /// empty slice. This is what the depth compositing of a dataset split
    /// across processes merges.
    pub fn view_depths(&self, rows: Range<u32>, sink: &mut impl FnMut(u32, u32, &[Depth])) {
        match &self.view {
            View::Ortho(v) => v.view_depths(rows, sink),
            View::Perspective(_) => {
                let mut depths = Vec::with_capacity((self.s * self.s) as usize);
                self.trace_rows(rows, &mut |x, y, hits| {
                    depths.clear();
                    if hits.iter().all(Option::is_none) {
                        return sink(x, y, &depths);
                    }
                    depths.extend(hits.iter().map(|h| match h {
                        Some(h) => Depth {
                            key: h.t,
                            id: h.particle,
                            normal: [h.view_normal.x as f32, h.view_normal.y as f32],
                        },
                        None => Depth::MISS,
                    }));
                    sink(x, y, &depths);
                })
            }
        }
    }

    /// The camera this view was prepared for.
    pub fn camera(&self) -> &Camera {
        &self.cam
    }

    /// Samples taken per pixel side (`S` of a full sampler).
    pub fn spp(&self) -> u32 {
        self.s
    }

    /// Which strata of each pixel this sampler takes.
    pub fn strata(&self) -> Strata {
        self.strata
    }

    /// Rows per block for callers splitting the view across threads: a
    /// block of a whole multiple of it rasterises no band twice.
    pub fn band_pixels(&self) -> u32 {
        match &self.view {
            View::Ortho(v) => v.band_pixels(),
            View::Perspective(_) => splat::tile_pixels(self.s),
        }
    }
}
