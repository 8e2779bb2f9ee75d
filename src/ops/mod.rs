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

/// Every combination of the weight-reading kernels' defines (f16 weights, fused residual,
/// 4-aligned input rows, f16 weights read as 64-bit words), indexed by [`weight_variant`].
const WEIGHT_VARIANTS: [&[&str]; 16] = [
    &[],
    &["RESIDUAL"],
    &["W_F16"],
    &["W_F16", "RESIDUAL"],
    &["X4"],
    &["RESIDUAL", "X4"],
    &["W_F16", "X4"],
    &["W_F16", "RESIDUAL", "X4"],
    &[],
    &["RESIDUAL"],
    &["W_F16", "W_U64"],
    &["W_F16", "W_U64", "RESIDUAL"],
    &["X4"],
    &["RESIDUAL", "X4"],
    &["W_F16", "W_U64", "X4"],
    &["W_F16", "W_U64", "RESIDUAL", "X4"],
];

/// Defines for a kernel variant: f16 weights, a fused residual, vec4 input rows, and (`u64`, f16
/// only) weights loaded four halves per 64-bit word.
pub(crate) fn weight_variant(w: &GpuWeight, residual: bool, x4: bool, u64: bool) -> &'static [&'static str] {
    let f16 = w.dtype == WeightDType::F16;
    WEIGHT_VARIANTS[(residual as usize) | (f16 as usize) << 1 | (x4 as usize) << 2 | ((u64 && f16) as usize) << 3]
}

/// Variants of the kernels that read 32-byte weight words (`gemv_wide`, and `matmul_sg` /
/// `matmul_sg16` with `W_WIDE`; 4-aligned input rows), by residual, f16 and interleaved weights,
/// and (matmuls) 8-aligned input rows read as 32-byte words too; then (16..) the same for
/// interleaved weights in a texture (`W_TEX`), (24..) row-major conv weights in a texture, and
/// (28..) the matmuls on texture weights with their input copied into a texture (`X_TEX`), and
/// (32..) the conv likewise.
const WIDE_VARIANTS: [&[&str]; 36] = [
    &["W_WIDE", "X4"],
    &["W_WIDE", "X4", "RESIDUAL"],
    &["W_WIDE", "X4", "W_F16"],
    &["W_WIDE", "X4", "W_F16", "RESIDUAL"],
    &["W_WIDE", "X4", "W_IL"],
    &["W_WIDE", "X4", "RESIDUAL", "W_IL"],
    &["W_WIDE", "X4", "W_F16", "W_IL"],
    &["W_WIDE", "X4", "W_F16", "RESIDUAL", "W_IL"],
    &["W_WIDE", "X4", "X8"],
    &["W_WIDE", "X4", "X8", "RESIDUAL"],
    &["W_WIDE", "X4", "X8", "W_F16"],
    &["W_WIDE", "X4", "X8", "W_F16", "RESIDUAL"],
    &["W_WIDE", "X4", "X8", "W_IL"],
    &["W_WIDE", "X4", "X8", "RESIDUAL", "W_IL"],
    &["W_WIDE", "X4", "X8", "W_F16", "W_IL"],
    &["W_WIDE", "X4", "X8", "W_F16", "RESIDUAL", "W_IL"],
    &["W_WIDE", "X4", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "RESIDUAL", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "W_F16", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "W_F16", "RESIDUAL", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "RESIDUAL", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "W_F16", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "W_F16", "RESIDUAL", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "W_TEX"],
    &["W_WIDE", "X4", "RESIDUAL", "W_TEX"],
    &["W_WIDE", "X4", "W_F16", "W_TEX"],
    &["W_WIDE", "X4", "W_F16", "RESIDUAL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "X_TEX", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "X_TEX", "RESIDUAL", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "X_TEX", "W_F16", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X8", "X_TEX", "W_F16", "RESIDUAL", "W_IL", "W_TEX"],
    &["W_WIDE", "X4", "X_TEX", "W_TEX"],
    &["W_WIDE", "X4", "X_TEX", "RESIDUAL", "W_TEX"],
    &["W_WIDE", "X4", "X_TEX", "W_F16", "W_TEX"],
    &["W_WIDE", "X4", "X_TEX", "W_F16", "RESIDUAL", "W_TEX"],
];

/// Defines of a 32-byte-word kernel for weights `w`, with or without a fused residual, with or
/// without 32-byte input words (`x8`).
pub(crate) fn wide_variant(w: &GpuWeight, residual: bool, x8: bool) -> &'static [&'static str] {
    wide_variant_x(w, residual, x8, false)
}

/// [`wide_variant`], with the input read from a texture (`x_tex`: matmuls on interleaved texture
/// weights, with 32-byte input words; the conv on row-major texture weights).
pub(crate) fn wide_variant_x(w: &GpuWeight, residual: bool, x8: bool, x_tex: bool) -> &'static [&'static str] {
    let (r, f16) = (residual as usize, (w.dtype == WeightDType::F16) as usize);
    if x_tex {
        assert!(w.is_texture() && x8 == w.interleaved, "texture inputs go with texture weights (interleaved: 32-byte input words)");
        return WIDE_VARIANTS[if w.interleaved { 28 } else { 32 } + (r | f16 << 1)];
    }
    if w.is_texture() && w.interleaved {
        return WIDE_VARIANTS[16 + (r | f16 << 1 | (x8 as usize) << 2)];
    }
    if w.is_texture() {
        assert!(!x8, "row-major texture weights are read with vec4 inputs");
        return WIDE_VARIANTS[24 + (r | f16 << 1)];
    }
    WIDE_VARIANTS[r | f16 << 1 | (w.interleaved as usize) << 2 | (x8 as usize) << 3]
}

/// Every kernel variant the engine can dispatch (validated by naga in `tests/shaders.rs`).
pub fn all_kernels() -> Vec<crate::gpu::Kernel> {
    use crate::gpu::Kernel;
    let mut v = Vec::new();
    for shader in ["matmul", "matmul_sg", "matmul_sg16", "matmul_wg", "gemv", "gemv_sg", "gemv_coop", "conv1d", "conv1d_sg"] {
        // The portable conv1d reads its input per element: no X4 variants.
        for (i, d) in WEIGHT_VARIANTS.iter().enumerate() {
            if !(shader == "conv1d" && i & 4 != 0) {
                v.push(Kernel { shader, entry: "main", defines: d });
            }
        }
    }
    for shader in ["gemv_wide", "matmul_sg", "matmul_sg16", "conv1d_sg"] {
        // Conv weights are never interleaved, and its inputs are read in vec4s.
        let n = if shader == "conv1d_sg" { 4 } else { 16 };
        for d in WIDE_VARIANTS.iter().take(n) {
            v.push(Kernel { shader, entry: "main", defines: d });
        }
        // Texture weights: interleaved for the linear kernels, row-major for the conv.
        let tex: Vec<&&[&str]> = match shader {
            "conv1d_sg" => WIDE_VARIANTS[24..28].iter().chain(&WIDE_VARIANTS[32..]).collect(),
            "gemv_wide" => WIDE_VARIANTS[16..24].iter().collect(),
            // The matmuls also with their input in a texture.
            _ => WIDE_VARIANTS[16..24].iter().chain(&WIDE_VARIANTS[28..32]).collect(),
        };
        for d in tex {
            v.push(Kernel { shader, entry: "main", defines: d });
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
