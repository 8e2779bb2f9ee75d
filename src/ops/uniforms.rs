//! The kernels' uniform blocks as Rust structs: `#[repr(C)]` words in the order of the WGSL
//! `struct Params` they fill, so a launcher names each field instead of placing it in an array.
//! `tests/shaders.rs` checks every struct here against naga's reflection of the WGSL (member
//! names, offsets and size) for every registered variant of its shaders.

/// A kernel family's uniform block.
pub trait Uniform: bytemuck::Pod {
    /// Field names and byte offsets (what the WGSL struct must have).
    const FIELDS: Fields;
    /// The words a dispatch uploads.
    fn words(&self) -> &[u32] {
        bytemuck::cast_slice(bytemuck::bytes_of(self))
    }
}

macro_rules! uniform {
    ($(#[$m:meta])* $name:ident { $($(#[$fm:meta])* $f:ident: $t:ty),* $(,)? }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name { $($(#[$fm])* pub $f: $t),* }
        impl Uniform for $name {
            const FIELDS: Fields = &[$((stringify!($f), std::mem::offset_of!($name, $f))),*];
        }
    };
}

uniform! {
    /// `shaders/linear_io.wgsl`: every linear kernel (matmuls and GEMVs).
    LinearParams {
        m: u32, n: u32, k: u32,
        /// Weight row stride in quads.
        w_stride4: u32,
        x_offset: u32, x_stride: u32, out_offset: u32, out_stride: u32,
        /// Columns `split..` go to the second destination (`n`: none).
        split: u32, out2_offset: u32, out2_stride: u32,
        /// Rows per batch entry of the second destination.
        out2_rows: u32, out2_bstride: u32,
    }
}

uniform! {
    /// `shaders/layernorm_io.wgsl`: the layernorms.
    LayernormParams { rows: u32, c: u32, eps: f32, x_offset: u32, x_stride: u32 }
}

uniform! {
    /// `shaders/sample.wgsl`.
    SampleParams {
        rows: u32, vocab: u32, offset: u32, stride: u32,
        /// The draw index of this step in every row's stream.
        step: u32,
        /// The class masked below each row's minimum (`u32::MAX`: none).
        mask_id: u32,
    }
}

uniform! {
    /// `shaders/attention.wgsl`, `attention_sg.wgsl`, `attention_dec.wgsl` (`attention_params.wgsl`).
    AttentionParams {
        batch: u32, q_len: u32, kv_len: u32, heads: u32, hd: u32, scale: f32,
        /// 0 none, 1 causal, 2 additive.
        mask_mode: u32,
        q_pos0: u32,
        q_off: u32, q_rs: u32, q_bs: u32, k_off: u32, k_rs: u32, k_bs: u32, v_off: u32, v_rs: u32, v_bs: u32,
    }
}

uniform! {
    /// `shaders/conv_io.wgsl`: the 1-D convolutions.
    ConvParams {
        batch: u32, t_in: u32, t_out: u32, cin: u32, cout: u32, ksize: u32,
        stride: u32, pad: u32, dil: u32, up: u32,
        /// Input channels rounded up to quads.
        cin4: u32,
        w_stride4: u32,
    }
}

uniform! {
    /// `shaders/copy.wgsl`: offsets and strides in the copy's unit.
    CopyParams { batch: u32, rows: u32, cols: u32, src_off: u32, src_rs: u32, src_bs: u32, dst_off: u32, dst_rs: u32, dst_bs: u32, run: u32 }
}

uniform! {
    /// `shaders/softmax.wgsl`.
    SoftmaxParams { rows: u32, c: u32 }
}

uniform! {
    /// `shaders/embedding.wgsl`.
    EmbeddingParams { rows: u32, c: u32, stride: u32, ids_offset: u32, n_ids: u32 }
}

uniform! {
    /// `shaders/gather.wgsl`.
    GatherParams { n: u32 }
}

uniform! {
    /// `shaders/codebook.wgsl`.
    CodebookParams { rows: u32, dim: u32, codes: u32, stride: u32 }
}

uniform! {
    /// `shaders/activation.wgsl`.
    ActivationParams { n: u32, act: u32 }
}

uniform! {
    /// `shaders/elementwise.wgsl`: `alpha * a + beta * b`.
    ElementwiseParams { n: u32, b_len: u32, alpha: f32, beta: f32 }
}

uniform! {
    /// `shaders/upsample.wgsl`.
    UpsampleParams { batch: u32, t_in: u32, c: u32, factor: u32 }
}

uniform! {
    /// `shaders/gru.wgsl`.
    GruParams { batch: u32, hidden: u32, t_len: u32, step: u32, reverse: u32 }
}

uniform! {
    /// `shaders/fma_peak.wgsl` (the roofline's FMA rate).
    FmaParams { n: u32, iters: u32 }
}

/// Field names and byte offsets of a uniform struct.
pub type Fields = &'static [(&'static str, usize)];

/// The shaders whose `Params` each struct is, with its fields and size (for the reflection test).
pub fn registered() -> Vec<(&'static str, Fields, usize)> {
    use std::mem::size_of;
    let mut v = Vec::new();
    for s in ["matmul", "matmul_sg", "matmul_wg", "gemv", "gemv_sg", "gemv_wide", "gemv_coop"] {
        v.push((s, LinearParams::FIELDS, size_of::<LinearParams>()));
    }
    for s in ["layernorm", "layernorm_sg", "layernorm_coop"] {
        v.push((s, LayernormParams::FIELDS, size_of::<LayernormParams>()));
    }
    for s in ["attention", "attention_sg", "attention_dec"] {
        v.push((s, AttentionParams::FIELDS, size_of::<AttentionParams>()));
    }
    for s in ["conv1d", "conv1d_sg", "conv1d_wg"] {
        v.push((s, ConvParams::FIELDS, size_of::<ConvParams>()));
    }
    v.push(("sample", SampleParams::FIELDS, size_of::<SampleParams>()));
    v.push(("copy", CopyParams::FIELDS, size_of::<CopyParams>()));
    v.push(("softmax", SoftmaxParams::FIELDS, size_of::<SoftmaxParams>()));
    v.push(("embedding", EmbeddingParams::FIELDS, size_of::<EmbeddingParams>()));
    v.push(("gather", GatherParams::FIELDS, size_of::<GatherParams>()));
    v.push(("codebook", CodebookParams::FIELDS, size_of::<CodebookParams>()));
    v.push(("activation", ActivationParams::FIELDS, size_of::<ActivationParams>()));
    v.push(("elementwise", ElementwiseParams::FIELDS, size_of::<ElementwiseParams>()));
    v.push(("upsample", UpsampleParams::FIELDS, size_of::<UpsampleParams>()));
    v.push(("gru", GruParams::FIELDS, size_of::<GruParams>()));
    v.push(("fma_peak", FmaParams::FIELDS, size_of::<FmaParams>()));
    v
}
