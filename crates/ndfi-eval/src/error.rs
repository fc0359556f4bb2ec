use std::path::PathBuf;

use ndfi::image::ImageError;
use ndfi::metrics::MetricsError;
use ndfi::ndf::NdfError;
use ndfi::particles::synth::SynthError;
use ndfi::volume::VolumeError;

/// Why an evaluation could not run to the end.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The inner error's message is part of this one's, so it is not also
    /// its `source()`: an error chain would print it twice.
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error(transparent)]
    Synth(#[from] SynthError),
    #[error(transparent)]
    Ndf(#[from] NdfError),
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error(transparent)]
    Volume(#[from] VolumeError),
}

pub type Result<T, E = EvalError> = std::result::Result<T, E>;

impl EvalError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        EvalError::Io {
            path: path.into(),
            error: source,
        }
    }
}
