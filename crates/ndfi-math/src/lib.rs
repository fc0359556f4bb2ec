//! Small, dependency-free numerics shared by every ndfi crate: 3-vectors,
//! seeded hashing for deterministic sampling, and (later) the direction maps.

mod image;
mod rng;
mod vec3;

pub use image::Image;
pub use rng::{hash_u64, SplitMix64};
pub use vec3::Vec3;
