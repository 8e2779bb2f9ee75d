//! Multi-head attention over strided Q/K/V views (`shaders/attention.wgsl`): body-part attention
//! (additive mask), motion-word cross-attention and causal self-attention over a KV cache.

use super::uniforms::{AttentionParams, Uniform};
use super::{AttnSpec, MaskKind, Strides};
use crate::gpu::bounds::view_end;
use crate::gpu::shaders::{const_u32, const_u32_for, with_defines};
use crate::gpu::{groups_for, Bind, BufRef, GTensor, Graph, Kernel};

/// What in `spec` no attention kernel takes, if anything.
fn spec_error(spec: &AttnSpec, mask: Option<&GTensor>) -> Option<String> {
    let max_hd = 4 * const_u32("attention", "ATT_MAX_HD4") as usize;
    if !spec.head_dim.is_multiple_of(4) || spec.head_dim > max_hd {
        return Some(format!("head dim {} must be a multiple of 4 up to {max_hd}", spec.head_dim));
    }
    (spec.mask == MaskKind::Additive && mask.is_none()).then(|| "an additive mask needs its tensor".into())
}

/// The elements of the view `s` that an attention of `spec` reads, `rows` rows per sequence: every
/// head of every row (the causal rule only ever hides keys), none without queries.
fn view_reach(spec: &AttnSpec, s: Strides, rows: usize) -> u64 {
    let queries = spec.batch * spec.heads * spec.q_len;
    if queries == 0 {
        return 0;
    }
    view_end(s.offset, &[(spec.batch, s.batch_stride), (rows, s.row_stride)], spec.heads * spec.head_dim)
}

/// The additive mask's reach: `[q_len, kv_len]` where the rule reads it.
fn mask_reach(spec: &AttnSpec) -> u64 {
    if spec.mask == MaskKind::Additive && spec.batch * spec.heads > 0 { (spec.q_len * spec.kv_len) as u64 } else { 0 }
}

fn params(spec: &AttnSpec, qs: Strides, ks: Strides, vs: Strides) -> AttentionParams {
    let mode = match spec.mask {
        MaskKind::None => 0,
        MaskKind::Causal => 1,
        MaskKind::Additive => 2,
    };
    let u = |v: usize| v as u32;
    AttentionParams {
        batch: u(spec.batch), q_len: u(spec.q_len), kv_len: u(spec.kv_len), heads: u(spec.heads), hd: u(spec.head_dim),
        scale: spec.scale, mask_mode: mode, q_pos0: u(spec.q_pos0),
        q_off: u(qs.offset), q_rs: u(qs.row_stride), q_bs: u(qs.batch_stride),
        k_off: u(ks.offset), k_rs: u(ks.row_stride), k_bs: u(ks.batch_stride),
        v_off: u(vs.offset), v_rs: u(vs.row_stride), v_bs: u(vs.batch_stride),
    }
}

/// Whether the attention kernels can read keys and values of head dim `head_dim` from a texture
/// (`Backend::kv_cache`): the 32-byte-word kernels can (subgroup kernels, 64-bit integers, head
/// dim 64), given 8-aligned views.
pub fn reads_kv_texture(g: &Graph, head_dim: usize) -> bool {
    g.class(crate::gpu::OpClass::Attention).subgroups && g.words32 && head_dim == 64
}

/// Attention output `[batch, q_len, heads * head_dim]`. `mask` is required for
/// [`MaskKind::Additive`] (a `[q_len, kv_len]` tensor).
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn attention(g: &mut Graph, q: &GTensor, qs: Strides, k: &GTensor, ks: Strides, v: &GTensor, vs: Strides, spec: &AttnSpec, mask: Option<&GTensor>) -> GTensor {
    let out = g.temp("attention", &[spec.batch, spec.q_len, spec.heads * spec.head_dim]);
    let mask_buf = mask.map(|m| m.buf.clone()).unwrap_or_else(|| g.placeholder().buf);
    let vec4_views = [qs, ks, vs].iter().all(|s| s.offset % 4 == 0 && s.row_stride % 4 == 0 && s.batch_stride % 4 == 0);
    let x8_views = g.words32 && [qs, ks, vs].iter().all(|s| s.offset % 8 == 0 && s.row_stride % 8 == 0 && s.batch_stride % 8 == 0);
    let decode = spec.q_len <= const_u32("attention_dec", "ATT_DEC_MAX_Q") as usize && spec.mask != MaskKind::Additive;
    // A KV cache in a texture (`Backend::kv_cache`) is read by the 32-byte-word kernels only.
    let kv_tex = matches!(k.buf, BufRef::Texture(..));
    let refusal = spec_error(spec, mask).or_else(|| {
        if kv_tex != matches!(v.buf, BufRef::Texture(..)) {
            Some("keys and values must both be buffers or both textures".into())
        } else if kv_tex && !(reads_kv_texture(g, spec.head_dim) && x8_views) {
            Some("a KV texture needs subgroup kernels, 64-bit integers, head dim 64 and 8-aligned views".into())
        } else {
            None
        }
    });
    if let Some(why) = refusal {
        g.refuse("attention", why);
        return out;
    }
    let tex: &'static [&'static str] = if kv_tex { &["ATT_KV_TEX"] } else { &[] };
    let lanes = g.lanes as usize;
    let f = g.class(crate::gpu::OpClass::Attention);
    let (kern, invocations) = if f.subgroups && vec4_views && spec.head_dim == 64 && decode {
        // ATT_DEC_ROW_LANES lanes per query row, over the head dim; 32-byte words on CPU devices.
        let words: &'static [&'static str] = if x8_views { &["ATT_X8"] } else { &[] };
        let defines = g.lanes_variant(with_defines(words, tex));
        let rows_per_subgroup = lanes / const_u32_for("attention_dec", "ATT_DEC_ROW_LANES", defines) as usize;
        (Kernel { shader: "attention_dec", entry: "main", defines }, (spec.batch * spec.heads * spec.q_len).div_ceil(rows_per_subgroup) * lanes)
    } else if f.subgroups && vec4_views && matches!(spec.head_dim, 32 | 64) {
        // One subgroup per LANES query rows.
        // The additive mask is compiled in (llvmpipe runs both sides of a branch). Head dim 64 on
        // 8-aligned views reads 32-byte words where shaders have 64-bit integers.
        let head: &'static [&'static str] = match (spec.head_dim == 64, x8_views) {
            (true, true) => &["ATT_HD64", "ATT_X8"],
            (true, false) => &["ATT_HD64"],
            _ => &[],
        };
        let extra: Vec<&'static str> = tex.iter().copied().chain((spec.mask == MaskKind::Additive).then_some("ATT_MASK_ADD")).collect();
        let defines = g.lanes_variant(with_defines(head, &extra));
        (Kernel { shader: "attention_sg", entry: "main", defines }, spec.batch * spec.heads * spec.q_len.div_ceil(lanes) * lanes)
    } else {
        (Kernel { shader: "attention", entry: "main", defines: &[] }, spec.batch * spec.heads * spec.q_len)
    };
    let binds = [
        Bind::read("q", &q.buf, view_reach(spec, qs, spec.q_len)),
        Bind::read("k", &k.buf, view_reach(spec, ks, spec.kv_len)),
        Bind::read("v", &v.buf, view_reach(spec, vs, spec.kv_len)),
        Bind::read("mask", &mask_buf, mask_reach(spec)),
        Bind::write("out", &out.buf, out.numel() as u64),
    ];
    let label = format!("{} b{} q{} kv{} h{}", kern.shader, spec.batch, spec.q_len, spec.kv_len, spec.heads);
    g.dispatch("attention", label, kern, params(spec, qs, ks, vs).words(), &binds, groups_for(invocations));
    if super::has_texture_output(&kern) {
        g.texture_output_capable();
    }
    out
}

/// Attention weights `[batch, heads, q_len, kv_len]` (for attention maps).
pub fn attention_weights(g: &mut Graph, q: &GTensor, qs: Strides, k: &GTensor, ks: Strides, spec: &AttnSpec, mask: Option<&GTensor>) -> GTensor {
    let out = g.temp("attention_weights", &[spec.batch, spec.heads, spec.q_len, spec.kv_len]);
    let refusal = spec_error(spec, mask).or_else(|| matches!(k.buf, BufRef::Texture(..)).then(|| "the weights read keys from a buffer, not a KV texture".into()));
    if let Some(why) = refusal {
        g.refuse("attention_weights", why);
        return out;
    }
    let mask_buf = mask.map(|m| m.buf.clone()).unwrap_or_else(|| g.placeholder().buf);
    let kern = Kernel { shader: "attention", entry: "weights", defines: &["ATT_WEIGHTS"] };
    let binds = [
        Bind::read("q", &q.buf, view_reach(spec, qs, spec.q_len)),
        Bind::read("k", &k.buf, view_reach(spec, ks, spec.kv_len)),
        Bind::read("mask", &mask_buf, mask_reach(spec)),
        Bind::write("probs", &out.buf, out.numel() as u64),
    ];
    g.dispatch("attention_weights", "attention weights", kern, params(spec, qs, ks, ks).words(), &binds, groups_for(spec.batch * spec.heads * spec.q_len));
    out
}
