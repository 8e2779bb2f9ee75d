//! The paper's stages, each written once over [`crate::backend::Backend`]: the CLIP text tower,
//! the global-local transformer with its sampler, and the body-part VQ-VAE.

pub mod clip;
pub mod evaluator;
pub mod sampler;
pub mod transformer;
pub mod vqvae;
