//! Attention (per-query kernel and, on fixed-width subgroups, the subgroup kernel, or for one query
//! row of head dim 64 the decode kernel): body-part (additive mask, packed QKV view), motion-word cross-attention and causal
//! self-attention over a KV cache at an offset. Tolerance: atol 1e-5 + rtol 1e-4.

use crate::harness::*;
use attt2m::backend::{strides, Backend};
use attt2m::gpu::{KernelFamily, WeightDType};
use attt2m::ops::{AttnSpec, MaskKind, Strides};
use attt2m::{Rng, Tensor};

#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
fn run<B: Backend>(b: &mut B, q: &Tensor, qs: Strides, kv: &Tensor, ks: Strides, vs: Strides, spec: &AttnSpec, mask: Option<&Tensor>) -> (Tensor, Tensor) {
    let qt = b.input(q);
    let kvt = b.input(kv);
    let mt = mask.map(|m| b.constant("mask", m).unwrap());
    let o = b.attention((&qt, qs), (&kvt, ks), (&kvt, vs), spec, mt.as_ref());
    let w = b.attention_weights((&qt, qs), (&kvt, ks), spec, mt.as_ref());
    let mut r = b.read(&[&o, &w]).unwrap();
    let w = r.pop().unwrap();
    (r.pop().unwrap(), w)
}

#[allow(clippy::too_many_arguments)] // one case: its operands, views and spec
fn compare(label: &str, q: &Tensor, qs: Strides, kv: &Tensor, ks: Strides, vs: Strides, spec: &AttnSpec, mask: Option<&Tensor>) {
    let (want, want_w) = run(&mut cpu(), q, qs, kv, ks, vs, spec, mask);
    let _g = lock();
    // Both kernels where the adapter has fixed-width subgroups (lavapipe): per-query invocations and
    // the subgroup variant (head dims 32 and 64).
    let mut variants = vec![KernelFamily::Portable];
    if gpu_backend(WeightDType::F32).gpu.lanes != 0 {
        variants.push(KernelFamily::Subgroup);
    }
    for family in variants {
        let mut b = gpu_backend(WeightDType::F32);
        b.use_kernel_family(family);
        let (got, got_w) = run(&mut b, q, qs, kv, ks, vs, spec, mask);
        assert_close(&format!("{label} {}", family.label()), &got, &want, 1e-5, 1e-4);
        assert_close(&format!("{label} weights"), &got_w, &want_w, 1e-6, 1e-4);
    }
}

#[test]
fn body_part_attention_packed_qkv() {
    // Per-frame sequences of 28 tokens (5 parts + 23 joints), 4 heads of 32, Q|K|V packed in one row.
    for (frames, seed) in [(1, 1), (7, 2)] {
        let (l, c, heads) = (28, 128, 4);
        let mut rng = Rng::new(seed);
        let qkv = rng.tensor(&[frames * l, 3 * c], 1.0);
        let mut mask = Tensor::zeros(&[l, l]);
        for (i, v) in mask.data.iter_mut().enumerate() {
            if (i * 7 + 3) % 5 == 0 && i % (l + 1) != 0 {
                *v = -1e20;
            }
        }
        let spec = AttnSpec { batch: frames, q_len: l, kv_len: l, heads, head_dim: 32, scale: 1.0 / 32f32.sqrt(), mask: MaskKind::Additive, q_pos0: 0 };
        let s = |off| strides(off, 3 * c, l * 3 * c);
        compare("body-part attention", &qkv, s(0), &qkv, s(c), s(2 * c), &spec, Some(&mask));
    }
}

#[test]
fn cross_attention_tril_word_mask() {
    // Motion queries (k codes) against 77 word positions: code i sees words 0..=i.
    // (One query row of head dim 64 runs the decode kernel on lavapipe.)
    for (batch, q_len, heads, hd) in [(1, 1, 1, 4), (2, 5, 16, 64), (1, 50, 16, 64), (3, 13, 3, 12), (3, 1, 16, 64), (2, 2, 5, 64)] {
        let c = heads * hd;
        let mut rng = Rng::new((batch * 100 + q_len) as u64);
        let q = rng.tensor(&[batch, q_len, c], 1.0);
        let kv = rng.tensor(&[batch, 77, 2 * c], 1.0);
        let spec = AttnSpec { batch, q_len, kv_len: 77, heads, head_dim: hd, scale: 1.0 / (hd as f32).sqrt(), mask: MaskKind::Causal, q_pos0: 0 };
        compare("cross attention", &q, strides(0, c, q_len * c), &kv, strides(0, 2 * c, 77 * 2 * c), strides(c, 2 * c, 77 * 2 * c), &spec, None);
    }
}

#[test]
fn causal_self_attention_over_cache_offset() {
    // A decode step: 1 (or 3) new queries at position `pos` against a [batch, 51, c] cache.
    for (batch, q_len, pos, heads, hd) in [(1, 1, 0, 16, 64), (4, 1, 17, 16, 64), (8, 1, 49, 16, 64), (3, 2, 30, 7, 64), (2, 3, 7, 5, 8), (1, 51, 0, 2, 16), (2, 11, 5, 3, 64), (1, 9, 0, 2, 32)] {
        let (c, tmax) = (heads * hd, 51);
        let mut rng = Rng::new((pos * 31 + batch) as u64);
        let q = rng.tensor(&[batch, q_len, c], 1.0);
        let cache = rng.tensor(&[batch, tmax, 2 * c], 1.0);
        let spec = AttnSpec { batch, q_len, kv_len: pos + q_len, heads, head_dim: hd, scale: 0.125, mask: MaskKind::Causal, q_pos0: pos };
        compare("causal kv-cache attention", &q, strides(0, c, q_len * c), &cache, strides(0, 2 * c, tmax * 2 * c), strides(c, 2 * c, tmax * 2 * c), &spec, None);
    }
}

/// A self-attention KV cache from `Backend::kv_cache` (a texture on lavapipe, for head dim 64):
/// old rows written by `copy_into`, the new rows' K|V by `linear_split`, then read by the decode
/// kernel (1 query) and the subgroup kernel (3 and 9 queries), against the same ops on the CPU.
/// The projection stores its K|V texels itself (SPLIT_TEX) in gemv_wide (1 row, 64 inputs) and
/// the subgroup matmuls (matmul_sg, 8-row tiles up to 8 rows, TM16 above); gemv_sg (1 row, 40 inputs)
/// writes a pass tensor that is copied in.
#[test]
fn kv_cache_in_texture() {
    let (tmax, heads, hd, pos) = (51, 3, 64, 20);
    let c = heads * hd;
    for (batch, q_len, cin) in [(1, 1, 40), (1, 1, 64), (2, 1, 40), (2, 3, 64), (2, 9, 64)] {
        let mut rng = Rng::new((batch + q_len + cin) as u64);
        let (x, w, bias) = (rng.tensor(&[batch, q_len, cin], 1.0), rng.tensor(&[3 * c, cin], 0.3), rng.tensor(&[3 * c], 0.1));
        let old = rng.tensor(&[batch, pos, 2 * c], 1.0);
        let spec = AttnSpec { batch, q_len, kv_len: pos + q_len, heads, head_dim: hd, scale: 0.125, mask: MaskKind::Causal, q_pos0: pos };
        fn go<B: Backend>(b: &mut B, x: &Tensor, w: &Tensor, bias: &Tensor, old: &Tensor, spec: &AttnSpec, dims: (usize, usize, usize)) -> (Tensor, B::T) {
            let (batch, tmax, c) = dims;
            let (pos, q_len) = (spec.q_pos0, spec.q_len);
            let cache = b.kv_cache("kv", &[batch, tmax, 2 * c], spec.head_dim).unwrap();
            let (wt, bt) = (b.matrix("w", w).unwrap(), b.constant("b", bias).unwrap());
            let (xt, ot) = (b.input(x), b.input(old));
            let at = |row: usize| strides(row * 2 * c, 2 * c, tmax * 2 * c);
            b.copy_into(&ot, strides(0, 2 * c, pos * 2 * c), &cache, at(0), batch, pos, 2 * c);
            let q = b.linear_split(&xt, &wt, Some(&bt), Default::default(), c, &cache, at(pos));
            let vs = strides(c, 2 * c, tmax * 2 * c);
            let o = b.attention((&q, strides(0, c, q_len * c)), (&cache, at(0)), (&cache, vs), spec, None);
            (b.read(&[&o]).unwrap().remove(0), cache)
        }
        let (want, _) = go(&mut cpu(), &x, &w, &bias, &old, &spec, (batch, tmax, c));
        let _g = lock();
        let mut textured = false;
        for (label, mut b) in gpu_variants(WeightDType::F32, false, true) {
            // The plan of the projection alone: a copy into the texture only where unaligned.
            let mut p = gpu_variants(WeightDType::F32, false, true).into_iter().find(|(l, _)| *l == label).unwrap().1;
            let cache = p.kv_cache("kv", &[batch, tmax, 2 * c], hd).unwrap();
            let (wt, xt) = (p.matrix("w", &w).unwrap(), p.input(&x));
            let q = p.linear_split(&xt, &wt, None, Default::default(), c, &cache, strides(pos * 2 * c, 2 * c, tmax * 2 * c));
            let plan = p.describe_plan(&[&q]);
            if p.in_texture(&cache) {
                assert_eq!(plan.contains("copy to kv texture"), batch * q_len == 1 && cin % 32 != 0, "b{batch} q{q_len} cin {cin} {label}:\n{plan}");
            }
            let (got, cache) = go(&mut b, &x, &w, &bias, &old, &spec, (batch, tmax, c));
            assert_close(&format!("kv cache b{batch} q{q_len} cin {cin} {label}"), &got, &want, 1e-5, 1e-4);
            textured |= b.in_texture(&cache);
        }
        assert_eq!(textured, gpu_backend(WeightDType::F32).gpu.kv_textures, "the texture variant keeps its KV cache in a texture");
    }
}
