//! attt2m: AttT2M text-to-motion inference on handwritten WGSL compute kernels.
//!
//! Layout: [`gpu`] is the runtime (device, kernel choice, pipeline cache, planned graphs),
//! [`ops`] the kernel launchers (one module per operator, each dispatching the `shaders/*.wgsl`
//! kernels and variants of its op), [`mod@reference`] the scalar CPU reference of every op,
//! [`backend`] both behind one trait, [`model`] the paper's stages, [`io`] files in and out,
//! [`diag`] selftest, bench and the tuner, [`eval`] the paper's evaluation protocol.

/// A line to stderr that never panics: a closed or full stderr (`2>/dev/full`, a pipe whose
/// reader has gone) loses the line, not the run (`eprintln!` would panic, even in the signal
/// handler). The command line's only: the library prints nothing (it logs, `log`).
#[cfg(feature = "cli")]
macro_rules! note {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

pub mod backend;
#[cfg(feature = "cli")]
pub mod cli;
pub mod diag;
pub mod engine;
pub mod error;
pub(crate) mod expr;
pub mod eval;
pub mod gpu;
pub mod io;
pub mod model;
pub mod ops;
pub mod reference;
pub mod tensor;

pub use error::{Error, ErrorKind, Result};
/// The wgpu this crate is built on, for [`gpu::Gpu::from_device`] (an application's own device
/// must come from the same wgpu).
pub use wgpu;
pub use tensor::{Rng, Tensor};
