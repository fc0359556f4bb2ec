//! NDF imposters (thesis ch. 4, DESIGN §3 and §5): the bake that turns a
//! particle set into per-pixel, per-view histograms of visible normals, their
//! mip chain, and the safetensors-compatible imposter file.
//!
//! The bake takes its samples from `ndfi_raycast::Scene::sampler` (its
//! `view_normals`: the view normals of exactly the hits its `trace_rows` gives
//! the supersampled ground truth, with the same camera, sample positions and
//! winners), so NDF shading and ground truth differ only by normal binning.
//!
//! Memory: a bake holds the scene plus two views' f32 slices of every level
//! ([`BakeParams::peak_slice_bytes`]); the file is streamed view by view, one
//! view written while the next is sampled ([`bake_views`]).

mod bake;
mod effective;
mod error;
mod format;
mod render;

pub use bake::{
    bake, bake_interruptible, bake_view, bake_views, downsample_ndf, downsample_ndf_into,
    view_camera, BakeParams, BakeSummary, ViewConsumer, MAX_SLICE_BYTES, MAX_SPP, UP,
};
pub use effective::{
    effective_brdf, shade_effective, EffectiveBrdf, EFFECTIVE_FORMAT, MAX_LIGHT_RES,
};
pub use error::{NdfError, Result};
pub use format::{
    keys, level_resolutions, partial_path, Dtype, Imposter, ImposterInfo, LevelInfo, FORMAT_NAME,
    FORMAT_VERSION, MAX_HEADER_BYTES, MAX_RES, MAX_VIEWS,
};
pub use render::{
    levels_for, render_imposter, render_imposter_into, shade_view, views_for, MipChoice, ViewInterp,
};
