//! Multi-head scaled dot-product attention with strided Q/K/V views (two-pass softmax, the
//! textbook form), and its weights.

use crate::ops::{AttnSpec, MaskKind, Strides};

fn keys_visible(spec: &AttnSpec, i: usize) -> usize {
    match spec.mask {
        MaskKind::Causal => spec.kv_len.min(spec.q_pos0 + i + 1),
        _ => spec.kv_len,
    }
}

/// Attention weights `[batch, heads, q_len, kv_len]` (zero where masked by the causal rule).
pub fn attention_weights(q: &[f32], qs: Strides, k: &[f32], ks: Strides, spec: &AttnSpec, mask: Option<&[f32]>) -> Vec<f32> {
    let (hd, kv) = (spec.head_dim, spec.kv_len);
    let mut probs = vec![0f32; spec.batch * spec.heads * spec.q_len * kv];
    for b in 0..spec.batch {
        for h in 0..spec.heads {
            for i in 0..spec.q_len {
                let qb = qs.offset + b * qs.batch_stride + i * qs.row_stride + h * hd;
                let n = keys_visible(spec, i);
                let mut s = vec![f32::NEG_INFINITY; kv];
                for (j, sj) in s.iter_mut().enumerate().take(n) {
                    let kb = ks.offset + b * ks.batch_stride + j * ks.row_stride + h * hd;
                    let mut d = 0f32;
                    for t in 0..hd {
                        d += q[qb + t] * spec.scale * k[kb + t];
                    }
                    if spec.mask == MaskKind::Additive {
                        d += mask.expect("additive mask")[i * kv + j];
                    }
                    *sj = d;
                }
                let m = s.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                let e: Vec<f32> = s.iter().map(|&v| if v == f32::NEG_INFINITY { 0.0 } else { (v - m).exp() }).collect();
                let sum: f32 = e.iter().sum();
                let pb = ((b * spec.heads + h) * spec.q_len + i) * kv;
                for j in 0..kv {
                    probs[pb + j] = e[j] / sum;
                }
            }
        }
    }
    probs
}

/// Attention output `[batch, q_len, heads * head_dim]`.
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn attention(q: &[f32], qs: Strides, k: &[f32], ks: Strides, v: &[f32], vs: Strides, spec: &AttnSpec, mask: Option<&[f32]>) -> Vec<f32> {
    let probs = attention_weights(q, qs, k, ks, spec, mask);
    let (hd, kv, c) = (spec.head_dim, spec.kv_len, spec.heads * spec.head_dim);
    let mut out = vec![0f32; spec.batch * spec.q_len * c];
    for b in 0..spec.batch {
        for h in 0..spec.heads {
            for i in 0..spec.q_len {
                let pb = ((b * spec.heads + h) * spec.q_len + i) * kv;
                let ob = (b * spec.q_len + i) * c + h * hd;
                for j in 0..kv {
                    let p = probs[pb + j];
                    if p == 0.0 {
                        continue;
                    }
                    let vb = vs.offset + b * vs.batch_stride + j * vs.row_stride + h * hd;
                    for t in 0..hd {
                        out[ob + t] += p * v[vb + t];
                    }
                }
            }
        }
    }
    out
}
