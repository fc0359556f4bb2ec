//! The volume rendering baseline of the thesis (§3.1): particles splatted
//! into a mip-mapped density volume, ray marched with gradient shading, and
//! blended with direct particle rendering where particles are large on
//! screen.
//!
//! # Choices
//! * **Stored gradient.** Each voxel holds `ρ` and the analytic `∇ρ` of the
//!   splatted Gaussians (16 bytes), as the thesis does: one trilinear fetch
//!   of 8 adjacent records per sample, against 7 fetches for central
//!   differences, and normals from the exact kernel derivative instead of a
//!   difference of interpolants. Mip levels average gradients, which is the
//!   gradient of the averaged density. Cost: 4× the memory of a density-only
//!   grid ([`state_bytes`]).
//! * **Continuous compositing model.** A sample's opacity is
//!   `1 − exp(−κ·step)`, so the composited opacity is exactly
//!   `1 − exp(−Σ κ_k·step_k)`, a midpoint-rule estimate of the continuous
//!   `1 − exp(−∫κ ds)`, consistent across step sizes and mip levels.
//! * **Coordinates.** Everything is relative to the data's frame centre `c`
//!   (docs/design.md §2), as the cameras' rays are.
//! * **Determinism.** Splatting is parallel over z-slabs, each owned by one
//!   task and summed in particle order: no float atomics, bit-identical
//!   volumes and images for any thread count.

#![forbid(unsafe_code)]

mod blend;
mod error;
mod grid;
mod march;

pub use blend::{render_blend, BlendParams};
pub use error::VolumeError;
pub use grid::{
    mip_dims, state_bytes, Grid, Kernel, Volume, VolumeParams, Voxel, BLOCK, KERNEL_CUTOFF,
    VOXEL_BYTES,
};
pub use march::{
    composite_back_to_front, render_volume, Accum, Footprint, Sample, Shading, TransferFunction,
    OPAQUE,
};
