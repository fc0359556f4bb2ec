//! Particle data for ndfi: the [`ParticleSet`] (structure of arrays), the
//! [`Limits`] guard, and the readers and writers for the files scientists have.
//!
//! Readers validate everything they return: positions are finite and radii are
//! positive, so code downstream of a reader never has to fail on user input.

pub mod dcd;
pub mod elements;
mod error;
pub mod gro;
pub mod lammps;
mod limits;
pub mod mmap;
pub mod mmpld;
mod options;
pub mod pdb;
mod read;
mod set;
pub mod synth;
mod text;
pub mod xtc;
pub mod xyz;

pub use error::{Location, ParticleError, Result};
pub use limits::Limits;
pub use options::{RadiusRule, ReadOptions, TypeKey, DEFAULT_RADIUS};
pub use read::{compression_of, read_bytes, read_path, Compression, Format};
pub use set::{
    uniform_rgb, BoundingSphere, Checksum, Elements, ListInfo, ParticleSet, Scale, Share,
    SourceInfo, ValueColumn,
};
