//! One error type for the library; the CLI maps it to exit codes.

use std::path::PathBuf;

/// Everything that can go wrong between a scenario file and a control.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The user's input (a scenario, a command-line value, a model) is invalid. The message says
    /// which key or value and why; the CLI exits with code 2.
    #[error("{0}")]
    Input(String),
    /// A recording could not be written, or a viewer could not be reached.
    #[error("recording: {0}")]
    Recording(String),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    pub(crate) fn input(msg: impl Into<String>) -> Self {
        Error::Input(msg.into())
    }
}

/// The library's result type, with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
