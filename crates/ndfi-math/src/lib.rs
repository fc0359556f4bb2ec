//! Small, dependency-free numerics shared by every ndfi crate: 3-vectors,
//! the linear RGBA image buffer, the sRGB transfer curve, seeded hashing for
//! deterministic sampling, the direction maps: the octahedral grid of
//! baked view directions ([`octa`]) and the normal-bin mappings
//! ([`normal_map`]), and the CPU-feature tokens and prefetch hint of every
//! crate's SIMD kernels ([`cpu`]).

mod color;
pub mod cpu;
mod image;
pub mod normal_map;
pub mod octa;
mod rng;
mod vec3;

pub use color::{linear_to_srgb, srgb_to_linear};
pub use image::Image;
pub use normal_map::{NormalBins, NormalMapping};
pub use octa::ViewGrid;
pub use rng::{hash_u64, SplitMix64};
pub use vec3::Vec3;
