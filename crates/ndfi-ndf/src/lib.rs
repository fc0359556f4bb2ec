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
//!
//! Modules import only those below them. From the bottom: `error`;
//! `container` (the safetensors frame: header length, JSON, metadata
//! strings, tensor table); `layout` (element types, mip sides, the
//! [`Channel`]s beside the counts, dense tensor shapes); `mip` (the 2×2 rule
//! and the integer counts both forms hold); `params` ([`BakeParams`]);
//! `sparse::layout` (the sparse tensors and their checks); `header` (what
//! the metadata means, encoded and parsed); `film` (one view's counts and
//! channel sums as they are sampled, with their mips); `sparse::read` and
//! `sparse::write`; `format` (the dense writer and the [`Imposter`]
//! reader); `hits` (a view's samples detached from a scene); `bake` (the
//! per-view loop and the file bake); `render` (shading a file); `live` (the
//! NDF of one camera, on the film and the shading); `convert` and
//! `effective` on top.

#![forbid(unsafe_code)]

mod bake;
mod container;
mod convert;
mod effective;
mod error;
mod film;
mod format;
mod header;
mod hits;
mod layout;
mod live;
mod mip;
mod params;
mod render;
mod sparse;

pub use bake::{
    bake, bake_interruptible, bake_to_file, bake_view, bake_views, scene_views, view_camera,
    BakeSummary, FileBake, ViewConsumer, ViewPreparer, ViewSource,
};
pub use container::{format_of, MAX_HEADER_BYTES};
pub use convert::convert;
pub use effective::{
    effective_brdf, shade_effective, EffectiveBrdf, EFFECTIVE_FORMAT, MAX_LIGHT_RES,
};
pub use error::{NdfError, Result};
pub use format::{partial_path, Imposter, DECODED_CACHE_BYTES};
pub use header::{
    keys, DatasetInfo, ImposterInfo, LevelInfo, FORMAT_NAME, FORMAT_VERSION, FORMAT_VERSION_SPARSE,
};
pub use hits::ViewHits;
pub use layout::{level_resolutions, level_sizes, Channel, Dtype, MAX_RES, MAX_VIEWS};
pub use live::{LiveNdf, LiveParams, PERSPECTIVE_BLOCK};
pub use mip::{downsample_ndf, downsample_ndf_into, downsample_rect_into};
pub use params::{BakeParams, Repr, MAX_SLICE_BYTES, MAX_SPP, UP};
pub use render::{
    levels_for, render_imposter, render_imposter_into, shade_view, views_for, MipChoice, ViewInterp,
};
pub use sparse::{SparseForm, SparseInfo};
