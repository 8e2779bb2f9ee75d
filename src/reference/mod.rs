//! Scalar CPU references: plain loops, one function per operator, the ground truth every WGSL
//! kernel is tested against (and the engine's CPU path).

pub mod activation;
pub mod attention;
pub mod codebook;
pub mod conv1d;
pub mod copy;
pub mod elementwise;
pub mod embedding;
pub mod gather;
pub mod gru;
pub mod layernorm;
pub mod linear;
pub mod sample;
pub mod softmax;
pub mod peak;
pub mod upsample;
