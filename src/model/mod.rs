//! The paper's stages, each written once over [`crate::backend::Backend`].

pub mod vqvae;
