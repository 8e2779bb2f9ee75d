//! The paper's stages, each written once over [`crate::backend::Backend`]: the CLIP text tower,
//! the global-local transformer with its sampler (and its long-motion composition), and the body-part VQ-VAE; and the T2M
//! evaluator that scores them (`attt2m eval`).

pub mod clip;
pub mod compose;
pub mod evaluator;
pub mod sampler;
pub mod transformer;
pub mod vqvae;
