//! ndfi: scale-consistent rendering of particle datasets with NDF imposters.
//!
//! This crate re-exports the focused crates so applications (the CLI, the
//! viewer) depend on one name.

#![forbid(unsafe_code)]

pub use ndfi_color as color;
pub use ndfi_image as image;
pub use ndfi_math as math;
pub use ndfi_metrics as metrics;
pub use ndfi_ndf as ndf;
pub use ndfi_particles as particles;
pub use ndfi_pov as pov;
pub use ndfi_raycast as raycast;
pub use ndfi_shade as shade;
pub use ndfi_volume as volume;

pub mod live;
pub mod spec;
