//! Kernel launchers: shapes to uniforms and dispatch geometry, one module per operator (each
//! picks among its op's kernels and variants in `shaders/`). Each records into a
//! [`Graph`](crate::gpu::Graph); its scalar twin is in [`crate::reference`].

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
pub mod spec;
pub mod uniforms;
pub mod upsample;
pub mod variant;

pub use spec::*;

use variant::WeightRead;

/// The kernel variants the launchers dispatch (validated by naga in `tests/shaders.rs`): every
/// valid [`WeightRead`] of each weight-reading shader, a listed set for the others, each with
/// its compiled-in epilogues, texture outputs and (subgroup kernels) every subgroup width.
/// `tests/cli_generate.rs` checks that what a generation compiles is among them.
pub fn all_kernels() -> Vec<crate::gpu::Kernel> {
    use crate::gpu::Kernel;
    let mut v = Vec::new();
    for shader in WEIGHT_SHADERS {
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
        ("attention_dec", "main", &["ATT_X8"]),
        ("attention_dec", "main", &["ATT_X8", "ATT_KV_TEX"]),
        ("elementwise", "main", &[]),
        ("gather", "main", &[]),
        ("gru", "main", &[]),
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
        // Dispatched by the runtime when a device opens (gpu/probe.rs).
        ("subgroup_probe", "main", &[]),
        // Dispatched by `attt2m bench` for the roofline (diag/roofline.rs).
        ("fma_peak", "main", &[]),
    ] {
        v.push(Kernel { shader, entry, defines });
    }
    // The subgroup matmul's 16-row tiles, the wide GEMV's multi-row passes (2 to
    // GEMV_WIDE_MAX_ROWS rows) and gemv_coop's subgroup reduction (any subgroup size), each on
    // every base of its shader.
    for (shader, extra) in [("matmul_sg", &["TM16"][..]), ("gemv_wide", &["ROWS2", "ROWS4"]), ("gemv_coop", &["SG_REDUCE"])] {
        let twins: Vec<Kernel> = v.iter().filter(|k| k.shader == shader).flat_map(|k| extra.iter().map(move |d| Kernel { defines: crate::gpu::shaders::with_defines(k.defines, &[d]), ..*k })).collect();
        v.extend(twins);
    }
    // The compiled-in epilogues: every base with one of them (in turn), and each shader's first
    // base with all of them, so every epilogue define's code is validated on every shader (it does
    // not depend on how the base loads its operands; tests/cli_generate.rs checks what a
    // generation compiles against both halves).
    let bases: Vec<Kernel> = v.iter().copied().filter(|k| WEIGHT_SHADERS.contains(&k.shader)).collect();
    let mut first = std::collections::HashSet::new();
    for (i, k) in bases.iter().enumerate() {
        let all = epilogues(k);
        let with = |e: &[&'static str]| Kernel { defines: crate::gpu::shaders::with_defines(k.defines, e), ..*k };
        if first.insert(k.shader) {
            v.extend(all.iter().skip(1).map(|e| with(e)));
        } else {
            v.push(with(all[1 + i % (all.len() - 1)]));
        }
    }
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

// What each shader's launcher proves lives beside the shader sources, where the runtime reads it.
pub use crate::gpu::shaders::{compiled_unchecked, UNCHECKED_SHADERS};

/// Whether a shader is a subgroup kernel, built per subgroup width (`LANES=N`; shaders/lanes.wgsl).
pub fn is_subgroup_kernel(shader: &str) -> bool {
    matches!(shader, "gemv_sg" | "gemv_wide" | "matmul_sg" | "conv1d_sg" | "layernorm_sg" | "attention_sg" | "attention_dec")
}

/// The shaders that read a weight matrix ([`WeightRead`] variants, compiled-in epilogues).
pub const WEIGHT_SHADERS: [&str; 10] = ["matmul", "matmul_sg", "matmul_wg", "gemv", "gemv_sg", "gemv_wide", "gemv_coop", "conv1d", "conv1d_sg", "conv1d_wg"];

/// The defines of a compiled-in epilogue (input ReLU, bias, activation, split output).
pub const EPILOGUE_DEFINES: [&str; 8] = ["X_RELU", "BIAS", "ACT_RELU", "ACT_GELU", "ACT_QUICK_GELU", "ACT_LEAKY_RELU", "SPLIT", "SPLIT_TEX"];

/// Every epilogue a weight-reading kernel variant can be built with, the empty one first: the
/// convs take an input ReLU and an activation; the linear kernels also a bias and a split output
/// (not with a residual), into a texture for `gemv_wide` and the subgroup tiles.
pub fn epilogues(k: &crate::gpu::Kernel) -> Vec<&'static [&'static str]> {
    let conv = k.shader.starts_with("conv1d");
    let residual = k.defines.contains(&"RESIDUAL");
    let splits = match (conv, residual || k.defines.contains(&"OUT_TEX"), matches!(k.shader, "gemv_wide" | "matmul_sg")) {
        (true, _, _) | (false, true, _) => 1,
        (false, false, false) => 2,
        (false, false, true) => 3,
    };
    let mut v = Vec::new();
    for x_relu in [false, true] {
        for act in [None, Some("ACT_RELU"), Some("ACT_GELU"), Some("ACT_QUICK_GELU"), Some("ACT_LEAKY_RELU")] {
            for bias in if conv { &[false][..] } else { &[false, true][..] } {
                for split in 0..splits {
                    let list: Vec<&'static str> = [x_relu.then_some("X_RELU"), bias.then_some("BIAS"), act, (split >= 1).then_some("SPLIT"), (split == 2).then_some("SPLIT_TEX")].into_iter().flatten().collect();
                    v.push(crate::gpu::shaders::with_defines(&[], &list));
                }
            }
        }
    }
    v
}

/// Whether a kernel variant has an `OUT_TEX` twin that writes its output into the input texture
/// instead, for `Graph::fuse_texture_outputs`; launchers mark such dispatches (the subgroup
/// matmuls only where their output is whole rows of a multiple of 16 columns).
pub fn has_texture_output(k: &crate::gpu::Kernel) -> bool {
    match k.shader {
        "layernorm_sg" => k.defines.contains(&"LN_X8"),
        "matmul_sg" => !k.defines.iter().any(|d| matches!(*d, "RESIDUAL" | "SPLIT")),
        "attention_sg" | "attention_dec" => k.entry == "main",
        _ => false,
    }
}
