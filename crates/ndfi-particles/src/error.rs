use std::fmt;
use std::path::PathBuf;

/// Where in a file a problem was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// Byte offset from the start of the (decompressed) file.
    Offset(u64),
    /// 1-based line number of a text file.
    Line(u64),
    /// The problem concerns the file as a whole.
    File,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Offset(o) => write!(f, "byte offset {o}"),
            Location::Line(l) => write!(f, "line {l}"),
            Location::File => Ok(()),
        }
    }
}

/// Every failure of a reader or writer names the file and, where it can, the
/// byte offset or line at fault.
#[derive(Debug, thiserror::Error)]
pub enum ParticleError {
    /// The inner error's message is part of this one's, so it is not also
    /// its `source()`: an error chain would print it twice.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}{}{}: {message}", path.display(), if matches!(location, Location::File) { "" } else { " at " }, location)]
    Format {
        path: PathBuf,
        location: Location,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    Unsupported { path: PathBuf, message: String },
}

impl ParticleError {
    pub fn format(
        path: impl Into<PathBuf>,
        location: Location,
        message: impl Into<String>,
    ) -> Self {
        ParticleError::Format {
            path: path.into(),
            location,
            message: message.into(),
        }
    }
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ParticleError::Io {
            path: path.into(),
            error: source,
        }
    }
    /// The location of the fault, if the error has one.
    pub fn location(&self) -> Option<Location> {
        match self {
            ParticleError::Format { location, .. } => Some(*location),
            _ => None,
        }
    }
}

pub type Result<T, E = ParticleError> = std::result::Result<T, E>;

/// Frame `frame` asked of a file of `frames` complete frames.
pub(crate) fn missing_frame(path: &std::path::Path, frame: usize, frames: usize) -> ParticleError {
    ParticleError::format(
        path,
        Location::File,
        format!(
            "frame {frame} (0-based) requested, but the file has {frames} complete frame{}",
            if frames == 1 { "" } else { "s" }
        ),
    )
}
