//! Typed errors of the engine. Every message names the file, tensor or argument at fault.

use std::path::PathBuf;

/// Everything that can go wrong in attt2m.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No GPU adapter (not even lavapipe) was found.
    #[error("no GPU adapter found{0}. On Linux install the software Vulkan driver: `apt-get install -y mesa-vulkan-drivers libvulkan1`")]
    NoAdapter(String),
    /// A device-side failure (request_device, validation, out of memory, ...).
    #[error("GPU error: {0}")]
    Gpu(String),
    /// Reading or writing a file failed. (Not a `source` field: the message already carries the
    /// OS error, and an error chain would print it twice.)
    #[error("{}: {error}", path.display())]
    Io { path: PathBuf, error: std::io::Error },
    /// A file exists but its content is not what was expected.
    #[error("{path}: {msg}")]
    Format { path: PathBuf, msg: String },
    /// A weights file does not match the schema (missing, unexpected or mis-shaped tensors).
    #[error("{path}: invalid weights:\n{}", problems.join("\n"))]
    Schema { path: PathBuf, problems: Vec<String> },
    /// A tensor has the wrong shape or dtype.
    #[error("tensor `{name}`: expected {expected}, got {got}")]
    Shape { name: String, expected: String, got: String },
    /// The device could not allocate memory for `what`. `available` is the memory the device can
    /// still give where that is known (free host memory for CPU devices such as lavapipe).
    #[error("out of device memory: {what} needs {} MB{}; run fewer sequences at once (generate --batch-size) or store weights as f16 (--f16)", mb(*needed), available.map(|a| format!(", about {} MB free", mb(a))).unwrap_or_default())]
    OutOfMemory { what: String, needed: u64, available: Option<u64> },
    /// The device was lost (driver reset, GPU removed, or destroyed); nothing on it can be used.
    #[error("GPU device lost: {0}. Open the engine again (a new device)")]
    DeviceLost(String),
    /// The caller cancelled the generation ([`crate::engine::CancelToken`] or a progress callback
    /// returning false); the engine stays usable.
    #[error("cancelled")]
    Cancelled,
    /// The run was interrupted (SIGINT/SIGTERM); no output of it was written.
    #[error("interrupted; no output was written")]
    Interrupted,
    /// A bad argument or input value.
    #[error("{0}")]
    Invalid(String),
}

fn mb(bytes: u64) -> String {
    format!("{:.1}", bytes as f64 / 1e6)
}

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Wraps an io error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), error: source }
    }
    /// A format error about `path`.
    pub fn format(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Format { path: path.into(), msg: msg.into() }
    }
    /// An invalid-argument error.
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::Invalid(msg.into())
    }
}
