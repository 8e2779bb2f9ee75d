//! Kernel launchers: shapes to uniforms and dispatch geometry, one module per `shaders/*.wgsl`.
//! Each records into a [`Graph`](crate::gpu::Graph); its scalar twin is in [`crate::reference`].

pub mod activation;
pub mod attention;
pub mod codebook;
pub mod conv1d;
pub mod copy;
pub mod elementwise;
pub mod embedding;
pub mod gather;
pub mod layernorm;
pub mod linear;
pub mod sample;
pub mod softmax;
pub mod spec;
pub mod upsample;

pub use spec::*;

use crate::gpu::{GpuWeight, WeightDType};

/// Defines for a kernel variant: f16 weights and/or a fused residual.
pub(crate) fn weight_variant(w: &GpuWeight, residual: bool) -> &'static [&'static str] {
    match (w.dtype, residual) {
        (WeightDType::F32, false) => &[],
        (WeightDType::F32, true) => &["RESIDUAL"],
        (WeightDType::F16, false) => &["W_F16"],
        (WeightDType::F16, true) => &["W_F16", "RESIDUAL"],
    }
}

/// Every kernel variant the engine can dispatch (validated by naga in `tests/shaders.rs`).
pub fn all_kernels() -> Vec<crate::gpu::Kernel> {
    use crate::gpu::Kernel;
    let mut v = Vec::new();
    let wv: [&'static [&'static str]; 4] = [&[], &["RESIDUAL"], &["W_F16"], &["W_F16", "RESIDUAL"]];
    for shader in ["matmul", "gemv", "conv1d"] {
        for d in wv {
            v.push(Kernel { shader, entry: "main", defines: d });
        }
    }
    for (shader, entry, defines) in [
        ("layernorm", "main", &[][..]),
        ("activation", "main", &[]),
        ("softmax", "main", &[]),
        ("attention", "main", &[]),
        ("attention", "weights", &["ATT_WEIGHTS"]),
        ("elementwise", "main", &[]),
        ("gather", "main", &[]),
        ("embedding", "main", &[]),
        ("embedding", "main", &["W_F16"]),
        ("upsample", "main", &[]),
        ("codebook", "main", &[]),
        ("codebook", "norms_main", &["CB_NORMS"]),
        ("sample", "main", &[]),
        ("copy", "main", &[]),
    ] {
        v.push(Kernel { shader, entry, defines });
    }
    v
}
