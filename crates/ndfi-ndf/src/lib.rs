//! NDF imposters (thesis ch. 4, docs/design.md §3 and §5): the bake that turns a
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
mod convert;
mod effective;
mod error;
mod format;
mod header;
mod hits;
mod layout;
mod live;
mod params;
mod render;
mod sparse;

pub use bake::{
    bake, bake_interruptible, bake_to_file, bake_view, bake_views, bake_views_from, downsample_ndf,
    downsample_ndf_into, downsample_rect_into, scene_views, view_camera, BakeSummary, DatasetInfo,
    FileBake, ViewConsumer, ViewPreparer, ViewSource,
};
pub use convert::convert;
pub use effective::{
    effective_brdf, shade_effective, EffectiveBrdf, EFFECTIVE_FORMAT, MAX_LIGHT_RES,
};
pub use error::{NdfError, Result};
pub use format::{partial_path, Imposter, DECODED_CACHE_BYTES};
pub use header::{
    keys, ImposterInfo, LevelInfo, FORMAT_NAME, FORMAT_VERSION, FORMAT_VERSION_SPARSE,
    MAX_HEADER_BYTES,
};
pub use hits::ViewHits;
pub use layout::{level_resolutions, level_sizes, Dtype, MAX_RES, MAX_VIEWS};
pub use live::{LiveNdf, LiveParams, PERSPECTIVE_BLOCK};
pub use params::{BakeParams, Repr, MAX_SLICE_BYTES, MAX_SPP, UP};
pub use render::{
    levels_for, render_imposter, render_imposter_into, shade_view, views_for, MipChoice, ViewInterp,
};
pub use sparse::{SparseForm, SparseInfo};
