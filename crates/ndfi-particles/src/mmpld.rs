//! (being written)
use std::path::Path;

use crate::error::{ParticleError, Result};
use crate::read::ReadOptions;
use crate::set::ParticleSet;

/// Parses a whole file already in memory. `path` names the file in errors.
pub fn parse(path: &Path, _bytes: &[u8], _opts: &ReadOptions) -> Result<ParticleSet> {
    Err(ParticleError::Unsupported {
        path: path.into(),
        message: "mmpld reader not yet implemented".into(),
    })
}
