//! Typed errors of the engine. Every message names the file, tensor or argument at fault.

use std::path::PathBuf;

/// Everything that can go wrong in attt2m. New variants may come in any release: match on
/// [`Error::kind`] for what to do, and print the error for what happened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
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
    /// A weights file that is not an engine bundle (a single component, or a file of another
    /// kind), where a bundle is needed.
    #[error("{path}: not a bundle: {msg}")]
    NotABundle { path: PathBuf, msg: String },
    /// A tokenizer file that cannot be used.
    #[error("{path}: bad tokenizer: {msg}")]
    Tokenizer { path: PathBuf, msg: String },
    /// An option with a value the engine cannot honour; `option` is its library name (the CLI
    /// flag is in the message).
    #[error("{msg}")]
    BadOption { option: &'static str, msg: String },
    /// A weights file does not match the schema (missing, unexpected or mis-shaped tensors).
    #[error("{path}: invalid weights:\n{}", problems.join("\n"))]
    Schema { path: PathBuf, problems: Vec<String> },
    /// A tensor has the wrong shape or dtype.
    #[error("tensor `{name}`: expected {expected}, got {got}")]
    Shape { name: String, expected: String, got: String },
    /// The device could not allocate memory for `what`. `available` is the memory the device can
    /// still give where that is known (free host memory for CPU devices such as lavapipe).
    #[error("out of device memory: {what} needs {} MB{}; run fewer sequences at once (a smaller batch) or store the weights as f16", mb(*needed), available.map(|a| format!(", about {} MB free", mb(a))).unwrap_or_default())]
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

/// What kind of failure an [`Error`] is: what a caller (or a C program, see `capi`) decides on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A file that does not exist.
    NotFound,
    /// A file of the wrong kind where a bundle is needed.
    NotABundle,
    /// A file whose content is damaged or not what its kind needs (weights, npy, JSON, pickle).
    CorruptFile,
    /// A tokenizer that cannot be loaded or cannot encode a text.
    BadTokenizer,
    /// An option out of range or contradicting another.
    BadOption,
    /// Input data (texts, features, codes) the model cannot take.
    InvalidInput,
    /// The device could not allocate.
    OutOfMemory,
    /// The device was lost.
    DeviceLost,
    /// No usable adapter.
    NoAdapter,
    /// Another device failure.
    Gpu,
    /// Reading or writing a file failed.
    Io,
    /// Cancelled by the caller.
    Cancelled,
    /// Interrupted by a signal.
    Interrupted,
}

impl Error {
    /// The kind of this error.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::NoAdapter(_) => ErrorKind::NoAdapter,
            Error::Gpu(_) => ErrorKind::Gpu,
            Error::Io { error, .. } if error.kind() == std::io::ErrorKind::NotFound => ErrorKind::NotFound,
            Error::Io { .. } => ErrorKind::Io,
            Error::Format { .. } | Error::Schema { .. } | Error::Shape { .. } => ErrorKind::CorruptFile,
            Error::NotABundle { .. } => ErrorKind::NotABundle,
            Error::Tokenizer { .. } => ErrorKind::BadTokenizer,
            Error::BadOption { .. } => ErrorKind::BadOption,
            Error::Invalid(_) => ErrorKind::InvalidInput,
            Error::OutOfMemory { .. } => ErrorKind::OutOfMemory,
            Error::DeviceLost(_) => ErrorKind::DeviceLost,
            Error::Cancelled => ErrorKind::Cancelled,
            Error::Interrupted => ErrorKind::Interrupted,
        }
    }

    /// A bad-option error about `option`.
    pub fn option(option: &'static str, msg: impl Into<String>) -> Self {
        Error::BadOption { option, msg: msg.into() }
    }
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
