//! attt2m: AttT2M text-to-motion inference on handwritten WGSL compute kernels.
//!
//! Layout: [`gpu`] is the runtime (device, pipeline cache, planned graphs), [`ops`] the kernel
//! launchers (one per `shaders/*.wgsl`), [`reference`] the scalar CPU reference of every op,
//! [`model`] the paper's stages, [`io`] files in and out.

pub mod backend;
pub mod cli;
pub mod diag;
pub mod engine;
pub mod error;
pub mod gpu;
pub mod io;
pub mod model;
pub mod ops;
pub mod reference;
pub mod tensor;

pub use error::{Error, Result};
pub use tensor::{Rng, Tensor};
