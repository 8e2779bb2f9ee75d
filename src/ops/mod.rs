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
pub mod variant;

pub use spec::*;

use variant::WeightRead;

/// Every kernel variant the engine can dispatch (validated by naga in `tests/shaders.rs`).
pub fn all_kernels() -> Vec<crate::gpu::Kernel> {
    use crate::gpu::Kernel;
    let mut v = Vec::new();
    for shader in ["matmul", "matmul_sg", "matmul_sg16", "matmul_wg", "gemv", "gemv_sg", "gemv_wide", "gemv_coop", "conv1d", "conv1d_sg"] {
        for r in WeightRead::all().filter(|r| r.for_shader(shader)) {
            v.push(Kernel { shader, entry: "main", defines: r.defines() });
        }
    }
    for (shader, entry, defines) in [
        ("layernorm", "main", &[][..]),
        ("layernorm_sg", "main", &["LN_X8"]),
        ("layernorm_coop", "main", &[]),
        ("layernorm_sg", "main", &[]),
        ("activation", "main", &[]),
        ("softmax", "main", &[]),
        ("attention", "main", &[]),
        ("attention", "weights", &["ATT_WEIGHTS"]),
        ("attention_sg", "main", &[]),
        ("attention_sg", "main", &["ATT_HD64"]),
        ("attention_sg", "main", &["ATT_MASK_ADD"]),
        ("attention_sg", "main", &["ATT_HD64", "ATT_MASK_ADD"]),
        ("attention_sg", "main", &["ATT_HD64", "ATT_X8"]),
        ("attention_sg", "main", &["ATT_HD64", "ATT_X8", "ATT_MASK_ADD"]),
        ("attention_sg", "main", &["ATT_HD64", "ATT_X8", "ATT_KV_TEX"]),
        ("attention_dec", "main", &[]),
        ("attention_dec", "main", &["ATT_KV_TEX"]),
        ("elementwise", "main", &[]),
        ("gather", "main", &[]),
        ("embedding", "main", &[]),
        ("embedding", "main", &["W_F16"]),
        ("embedding", "main", &["W_IL"]),
        ("embedding", "main", &["W_F16", "W_IL"]),
        ("embedding", "main", &["W_IL", "W_TEX"]),
        ("embedding", "main", &["W_F16", "W_IL", "W_TEX"]),
        ("upsample", "main", &[]),
        ("codebook", "main", &[]),
        ("codebook", "norms_main", &["CB_NORMS"]),
        ("sample", "main", &[]),
        ("copy", "main", &[]),
        ("copy", "main", &["COPY_VEC4"]),
        ("copy", "main", &["COPY_WIDE"]),
        ("copy", "main", &["COPY_TEX"]),
    ] {
        v.push(Kernel { shader, entry, defines });
    }
    // gemv_coop's subgroup reduction (any subgroup size).
    let sg_reduce: Vec<Kernel> = v.iter().filter(|k| k.shader == "gemv_coop").map(|k| Kernel { defines: crate::gpu::shaders::with_defines(k.defines, &["SG_REDUCE"]), ..*k }).collect();
    v.extend(sg_reduce);
    // The compiled-in input ReLU and epilogues (bias, activation, split output), each activation
    // in every linear and conv shader.
    let epilogues: Vec<Kernel> = v
        .iter()
        .filter(|k| k.shader.starts_with("matmul") || k.shader.starts_with("gemv") || k.shader.starts_with("conv1d"))
        .enumerate()
        .map(|(i, k)| {
            let act = ["ACT_RELU", "ACT_GELU", "ACT_QUICK_GELU"][i % 3];
            let extra: &[&str] = if k.shader.starts_with("conv1d") { &["X_RELU", act] } else { &["X_RELU", "BIAS", act, "SPLIT"] };
            Kernel { defines: crate::gpu::shaders::with_defines(k.defines, extra), ..*k }
        })
        .collect();
    v.extend(epilogues);
    // The split outputs into a texture (a KV cache) of gemv_wide and the subgroup matmuls.
    let split_textures: Vec<Kernel> = v
        .iter()
        .filter(|k| matches!(k.shader, "gemv_wide" | "matmul_sg" | "matmul_sg16") && k.defines.contains(&"SPLIT") && !k.defines.contains(&"RESIDUAL"))
        .map(|k| Kernel { defines: crate::gpu::shaders::with_defines(k.defines, &["SPLIT_TEX"]), ..*k })
        .collect();
    v.extend(split_textures);
    // Their twins that write the output into the input texture (gpu/fuse.rs).
    let texture_outputs: Vec<Kernel> = v.iter().filter(|k| has_texture_output(k)).map(|k| Kernel { defines: crate::gpu::shaders::with_defines(k.defines, &["OUT_TEX"]), ..*k }).collect();
    v.extend(texture_outputs);
    // The subgroup kernels at every subgroup width they are built for.
    v.into_iter()
        .flat_map(|k| {
            let widths: &[u32] = if is_subgroup_kernel(k.shader) { &crate::gpu::shaders::LANE_WIDTHS } else { &[0] };
            widths.iter().map(move |&l| if l == 0 { k } else { Kernel { defines: crate::gpu::shaders::with_defines(k.defines, &[crate::gpu::shaders::lanes_define(l)]), ..k } })
        })
        .collect()
}

/// Whether a shader is a subgroup kernel, built per subgroup width (`LANES=N`; shaders/lanes.wgsl).
pub fn is_subgroup_kernel(shader: &str) -> bool {
    matches!(shader, "gemv_sg" | "gemv_wide" | "matmul_sg" | "matmul_sg16" | "conv1d_sg" | "layernorm_sg" | "attention_sg" | "attention_dec")
}

/// Whether a kernel variant has an `OUT_TEX` twin that writes its output into the input texture
/// instead, for `Graph::fuse_texture_outputs`; launchers mark such dispatches (the subgroup
/// matmuls only where their output is whole rows of a multiple of 16 columns).
pub fn has_texture_output(k: &crate::gpu::Kernel) -> bool {
    match k.shader {
        "layernorm_sg" => k.defines.contains(&"LN_X8"),
        "matmul_sg" | "matmul_sg16" => !k.defines.iter().any(|d| matches!(*d, "RESIDUAL" | "SPLIT")),
        "attention_sg" | "attention_dec" => k.entry == "main",
        _ => false,
    }
}
