//! Particle data for ndfi: the [`ParticleSet`] (structure of arrays), the
//! [`Limits`] guard, and the readers and writers for the files scientists have.
//!
//! Readers validate everything they return: positions are finite and radii are
//! positive, so code downstream of a reader never has to fail on user input.

mod error;
mod limits;
mod set;

pub use error::{Location, ParticleError, Result};
pub use limits::Limits;
pub use set::{BoundingSphere, ListInfo, ParticleSet, SourceInfo};
