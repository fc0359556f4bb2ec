use thiserror::Error;

/// Why a volume could not be built. Rendering never fails once a volume exists.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum VolumeError {
    #[error("cannot build a density volume from an empty particle set")]
    Empty,
    #[error("particle {index} has a non-finite position or a negative or non-finite radius")]
    NotFinite { index: usize },
    #[error("grid must have at least 1 voxel along the longest axis, got {0}")]
    ZeroGrid(u32),
    #[error("voxel size {voxel} is not a positive finite number")]
    BadVoxel { voxel: f64 },
    #[error(
        "volume grid {dims:?} needs {bytes} bytes with its mip levels, over the budget of {budget} bytes"
    )]
    GridTooLarge {
        dims: [u64; 3],
        bytes: u64,
        budget: u64,
    },
}
