//! The library's error type. Every variant names the file (and line or record) at fault and,
//! where there is one, says how to fix it.

use std::path::PathBuf;

/// Errors returned by every fallible function of the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system error while reading or writing `path`.
    /// (The OS error is in the message, not a `source`, so `{:#}` chains print it once.)
    #[error("{}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },
    /// A text file has a malformed line.
    #[error("{}:{line}: {msg}", path.display())]
    Parse { path: PathBuf, line: usize, msg: String },
    /// A file is not in the expected format (truncated, corrupt, missing parts).
    #[error("{}: {msg}", path.display())]
    Format { path: PathBuf, msg: String },
    /// A configuration or argument value is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A computation went wrong at run time on valid input (e.g. a model produced NaN); the
    /// message names what failed and where.
    #[error("{0}")]
    Runtime(String),
}

/// Library result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), cause: source }
    }

    /// An [`Error::Format`] for `path`.
    pub fn format(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Format { path: path.into(), msg: msg.into() }
    }
}
