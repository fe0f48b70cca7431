//! The library's error type.
//!
//! Every error that comes from bad input names the file and, where there is one, the
//! field that was wrong and what was expected, so that the command line can print one
//! clear line and exit with status 2.

use std::path::{Path, PathBuf};

/// Errors raised by the `ra6d` library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read, written or renamed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but a field in it is missing, malformed or out of range.
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        /// The file concerned.
        path: PathBuf,
        /// The field (JSON key path, CSV column and line, PLY element, image property).
        field: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A JSON file is not valid JSON or does not have the expected structure.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file concerned.
        path: PathBuf,
        /// The parser's error (with line and column).
        #[source]
        source: serde_json::Error,
    },
    /// An image could not be decoded or encoded.
    #[error("{}: {source}", path.display())]
    Image {
        /// The file concerned.
        path: PathBuf,
        /// The codec's error.
        #[source]
        source: image::ImageError,
    },
    /// One setting of a run (a field of its configuration, e.g. `epochs`) has a bad
    /// value, or is missing where the others need it. The command line names it as its
    /// flag (`--epochs`).
    #[error("{setting}: {message}")]
    Setting {
        /// The setting's name (a configuration field, snake_case).
        setting: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A bad request that is not tied to one file or one setting.
    #[error("{0}")]
    Usage(String),
    /// A bug: something ra6d itself got wrong (a worker thread panicked), reported
    /// instead of lost.
    #[error("internal error: {0}")]
    Internal(String),
}

/// Result alias for the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Invalid`] for `path`, `field` and `message`.
    pub fn invalid(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            path: path.as_ref().to_path_buf(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// An [`Error::Setting`] for `setting` and `message`.
    pub fn setting(setting: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Setting {
            setting: setting.into(),
            message: message.into(),
        }
    }

    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }
}
