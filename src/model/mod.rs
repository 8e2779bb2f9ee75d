//! The paper's stages, each generic over [`crate::backend::Backend`].

pub mod clip;
