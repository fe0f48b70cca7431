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
    /// A file (or one part of it) could not be parsed by the library that reads it (EXR,
    /// OBJ, CSV, model weights); the parser's own error is kept as the source.
    #[error("{}: {field}: {source}", path.display())]
    Malformed {
        /// The file concerned.
        path: PathBuf,
        /// The part that failed (`EXR`, `weights`, `pixels`, `header`).
        field: String,
        /// The parser's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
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
    /// A picture could not be drawn (the plotting backend failed).
    #[error("{}: drawing failed: {source}", path.display())]
    Draw {
        /// The picture concerned.
        path: PathBuf,
        /// The backend's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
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

/// One field of a value that is wrong (a configuration, a PLY header, a camera matrix):
/// what a check returns before the caller knows which file or setting the value came
/// from. [`FieldError::in_file`] and [`FieldError::as_setting`] make the [`Error`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct FieldError {
    /// The field (a configuration key, a header element, `cam_K`).
    pub field: String,
    /// What is wrong and what was expected.
    pub message: String,
}

impl FieldError {
    /// A [`FieldError`] for `field` and `message`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The field is in `path`.
    pub fn in_file(self, path: impl AsRef<Path>) -> Error {
        Error::invalid(path, self.field, self.message)
    }

    /// The field is in `path` under `prefix` (`prefix/field`).
    pub fn in_file_at(self, path: impl AsRef<Path>, prefix: &str) -> Error {
        Error::invalid(path, format!("{prefix}/{}", self.field), self.message)
    }

    /// The field is a setting of a run.
    pub fn as_setting(self) -> Error {
        Error::setting(self.field, self.message)
    }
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

    /// An [`Error::Malformed`] for `path` and `field`, keeping the parser's `source`.
    pub fn malformed(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Error::Malformed {
            path: path.as_ref().to_path_buf(),
            field: field.into(),
            source: Box::new(source),
        }
    }

    /// An [`Error::Draw`] for `path`.
    pub fn draw(
        path: impl AsRef<Path>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Error::Draw {
            path: path.as_ref().to_path_buf(),
            source: Box::new(source),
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
