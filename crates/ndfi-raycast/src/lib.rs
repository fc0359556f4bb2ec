//! The sphere-glyph ray caster of ndfi: cameras and framing (docs/design.md §2),
//! first-hit queries over millions of spheres, the one sample loop that the
//! ground truth and the NDF bake share, ambient occlusion, and the
//! supersampled renderer.
//!
//! All geometry is relative to the frame centre `c` (the offset removed in
//! f64), so a translated dataset renders the same image.
//!
//! Modules import only those below them: `geom` (f32 vectors, the
//! ray–sphere formula, sample-grid spans), `bvh`, `camera` and `sample` at
//! the bottom; then `scene` (spheres, tree, single-ray queries); then the
//! two splatters, `ortho` (whole-view, with its SIMD depth test and all its
//! `unsafe` in `ortho::simd`) and `splat` (perspective tiles); then
//! `sampler`, which dispatches a view to one of them and holds the `Scene`
//! methods that make a sampler; `fast_ao` (the precomputed occlusion, its
//! own z-buffers over the scene) and `occlusion` (a sample's `A` by rays or
//! by that precompute, docs/design.md §4.10) beside them; `render` on top.

mod bvh;
mod camera;
mod fast_ao;
mod geom;
mod occlusion;
mod ortho;
mod render;
mod sample;
mod sampler;
mod scene;
mod splat;

pub use camera::{Camera, OrthoCamera, PerspectiveCamera, Ray, ViewBasis};
pub use fast_ao::{FastAo, FastAoParams};
pub use occlusion::{
    view_plane_normal, AoMethod, AoParams, Occlusion, SceneAo, DEFAULT_AO_RAYS, MAX_AO_RAYS,
};
pub use render::{render, render_occluded, render_pyramid, render_rows, ColorSource};
pub use sample::{sample_offset, sample_offsets, Strata};
pub use sampler::Sampler;
pub use scene::{Depth, Hit, Scene};
