//! The sphere-glyph ray caster of ndfi: cameras and framing (DESIGN §2),
//! first-hit queries over millions of spheres, the one sample loop that the
//! ground truth and the NDF bake share, and the supersampled renderer.
//!
//! All geometry is relative to the frame centre `c` (the offset removed in
//! f64), so a translated dataset renders the same image.

mod bvh;
mod camera;
mod ortho;
mod render;
mod sample;
mod splat;
mod trace;

pub use camera::{Camera, OrthoCamera, PerspectiveCamera, Ray, ViewBasis};
pub use render::{render, render_pyramid, render_rows, ColorSource};
pub use sample::{sample_offset, sample_offsets};
pub use trace::{Hit, Sampler, Scene};
