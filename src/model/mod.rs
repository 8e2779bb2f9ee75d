//! The paper's stages, written once over [`crate::backend::Backend`].

pub mod sampler;
pub mod transformer;
