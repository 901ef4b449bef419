//! The library's error type. The CLI maps these to one line on stderr and a non-zero exit code.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// No wgpu adapter matched the request (or none exists at all).
    #[error("{0}")]
    NoAdapter(String),
    #[error("could not open the GPU device: {0}")]
    Device(String),
    /// Settings (a config file, a flag) outside what the simulator, renderer or trainer take.
    #[error("invalid settings: {0}")]
    Config(String),
    /// A dataset, run or output folder that cannot serve the request: another run's, unfinished,
    /// of the wrong kind or size.
    #[error("{0}")]
    Dataset(String),
    /// Training cannot start on the data given, or it diverged.
    #[error("training: {0}")]
    Training(String),
    /// The adapter cannot do what is asked.
    #[error("GPU: {0}")]
    Gpu(String),
    /// A figure could not be drawn.
    #[error("drawing a plot: {0}")]
    Plot(String),
    /// Worker threads could not be started.
    #[error("could not start threads: {0}")]
    Threads(String),
    /// A caller's arguments that do not fit together (a misuse of the library, not a setting).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    #[error("GPU read-back failed: {0}")]
    ReadBack(String),
    /// The io error is in the message and not a `source`, so a chain printed with `{:#}` says it once.
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
    /// A file is not what its format says: a manifest, labels, an image, a model card, a run.
    #[error("{path}: {what}")]
    Format { path: String, what: String },
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// The user's input is at fault (settings, data, files), not the machine or the program: the
    /// CLI exits with 2 for these.
    pub fn is_input(&self) -> bool {
        matches!(self, Error::Config(_) | Error::Dataset(_) | Error::Format { .. } | Error::Io { .. })
    }
}

impl Error {
    pub fn io(path: impl AsRef<std::path::Path>, error: std::io::Error) -> Self {
        Error::Io { path: path.as_ref().display().to_string(), error }
    }

    pub fn format(path: impl AsRef<std::path::Path>, what: impl Into<String>) -> Self {
        Error::Format { path: path.as_ref().display().to_string(), what: what.into() }
    }
}
