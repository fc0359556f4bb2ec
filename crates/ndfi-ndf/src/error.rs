use std::path::PathBuf;

/// Every failure names the file and, where it can, the byte offset at fault.
#[derive(Debug, thiserror::Error)]
pub enum NdfError {
    /// The inner error's message is part of this one's, so it is not also
    /// its `source()`: an error chain would print it twice.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}{}: {message}", path.display(), offset.map(|o| format!(" at byte offset {o}")).unwrap_or_default())]
    Format {
        path: PathBuf,
        /// Byte offset from the start of the file, when the fault has one.
        offset: Option<u64>,
        message: String,
    },
    #[error("{}: incomplete imposter (state `{state}`): the bake that wrote it did not finish", path.display())]
    Incomplete { path: PathBuf, state: String },
    /// Parameters the caller chose that cannot be baked or drawn.
    #[error("invalid bake parameters: {0}")]
    Params(String),
    /// A malformed message between the processes of a job (their hits or
    /// tiles): no caller's choice, and no file's.
    #[error("job protocol: {0}")]
    Protocol(String),
    /// A broken contract between ndfi's own parts (a bug): what it was.
    #[error("internal error: {0}")]
    Internal(String),
    /// A view, level or pixel that the file does not have.
    #[error("{0}")]
    OutOfRange(String),
    /// The caller asked the bake to stop (see [`crate::bake_interruptible`]).
    #[error("interrupted: the unfinished file was removed")]
    Interrupted,
}

impl NdfError {
    pub(crate) fn format(
        path: &std::path::Path,
        offset: Option<u64>,
        m: impl Into<String>,
    ) -> Self {
        NdfError::Format {
            path: path.to_path_buf(),
            offset,
            message: m.into(),
        }
    }
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        NdfError::Io {
            path: path.to_path_buf(),
            error: source,
        }
    }
}

pub type Result<T, E = NdfError> = std::result::Result<T, E>;
