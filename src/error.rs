//! The library's error type. The CLI maps these to one line on stderr and a non-zero exit code.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// No wgpu adapter matched the request (or none exists at all).
    #[error("{0}")]
    NoAdapter(String),
    #[error("could not open the GPU device: {0}")]
    Device(String),
    /// A parameter is outside the range the simulator supports.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    #[error("GPU read-back failed: {0}")]
    ReadBack(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io { path: path.as_ref().display().to_string(), source }
    }
}
