//! Non-finite values through every float operator: inputs holding NaN, +inf and -inf give, at
//! every output element, the reference's class (NaN where it has NaN, the same infinity, a finite
//! value where it is finite, then within the op's tolerance), on every kernel family and load
//! variant. (Sampling has its own case in `sample.rs`: a NaN or +inf logit is flagged.)

use crate::harness::*;
use attt2m::backend::{strides, Backend};
use attt2m::gpu::WeightDType;
use attt2m::ops::{Act, AttnSpec, ConvOpts, ConvSpec, LinearOpts, MaskKind};
use attt2m::{Rng, Tensor};

/// `t` with NaN, +inf and -inf at a few spread positions.
fn poisoned(mut t: Tensor, seed: u64) -> Tensor {
    let n = t.numel();
    let mut rng = Rng::new(seed);
    for (k, v) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY].into_iter().enumerate() {
        let i = ((rng.range(0.0, 1.0) * n as f32) as usize + k * 7) % n;
        t.data[i] = v;
    }
    t
}

/// Runs `op` on the CPU reference and every GPU variant; each output must match the reference's
/// classes, finite values within `atol + rtol |ref|`.
macro_rules! compare {
    ($label:expr, $atol:expr, $rtol:expr, $coalesced:expr, $wide:expr, |$b:ident| $body:expr) => {{
        let want = { let $b = &mut cpu(); $body };
        let nonfinite = want.data.iter().filter(|v| !v.is_finite()).count();
        assert!(nonfinite > 0, "{}: the case should produce non-finite outputs", $label);
        let _g = lock();
        for dtype in [WeightDType::F32, WeightDType::F16] {
            for (variant, mut gb) in gpu_variants(dtype, $coalesced, $wide) {
                let got = { let $b = &mut gb; $body };
                assert_close(&format!("{} {variant} {dtype:?}", $label), &got, &want, $atol, $rtol);
            }
        }
    }};
}

fn read<B: Backend>(b: &mut B, t: &B::T) -> Tensor {
    b.read(&[t]).unwrap().remove(0)
}

#[test]
fn linear_layers() {
    for (m, k, n) in [(1, 64, 40), (9, 96, 33), (2, 40, 64)] {
        let mut rng = Rng::new((m * k + n) as u64);
        let x = poisoned(rng.tensor(&[m, k], 1.0), 1);
        // Weights are finite (the validator refuses others); f16-exact so both dtypes agree.
        let w = rng.tensor(&[n, k], 0.2).rounded_to_f16();
        let bias = rng.tensor(&[n], 0.1);
        compare!(format!("linear {m}x{k}->{n}"), 1e-4, 1e-4, true, true, |b| {
            let (xt, wt, bt) = (b.input(&x), b.matrix("w", &w).unwrap(), b.constant("b", &bias).unwrap());
            let y = b.linear(&xt, &wt, Some(&bt), LinearOpts { act: Act::Gelu, x_relu: false }, None);
            read(b, &y)
        });
    }
}

#[test]
fn temporal_conv() {
    let mut rng = Rng::new(4);
    let x = poisoned(rng.tensor(&[1, 17, 32], 1.0), 2);
    let w = rng.tensor(&[16, 32, 3], 0.2).rounded_to_f16();
    let bias = rng.tensor(&[16], 0.1);
    let spec = ConvSpec { ksize: 3, stride: 1, pad: 3, dil: 3, up: 1 };
    compare!("conv1d", 1e-4, 1e-4, true, true, |b| {
        let (xt, wt, bt) = (b.input(&x), b.conv_weight("w", &w).unwrap(), b.constant("b", &bias).unwrap());
        let y = b.conv1d(&xt, &wt, &bt, spec, ConvOpts { act: Act::None, x_relu: false }, None);
        read(b, &y)
    });
}

#[test]
fn layernorm_rows() {
    for (rows, c) in [(5, 64), (3, 1024), (4, 37)] {
        let mut rng = Rng::new(c as u64);
        let x = poisoned(rng.tensor(&[rows, c], 2.0), 3);
        let (g, bt) = (rng.tensor(&[c], 1.0), rng.tensor(&[c], 1.0));
        compare!(format!("layernorm {rows}x{c}"), 1e-5, 1e-5, true, false, |b| {
            let (xt, gt, btt) = (b.input(&x), b.constant("g", &g).unwrap(), b.constant("b", &bt).unwrap());
            let y = b.layernorm(&xt, &gt, &btt, 1e-5);
            read(b, &y)
        });
    }
}

#[test]
fn activations_softmax_elementwise_upsample_copy() {
    let mut rng = Rng::new(11);
    let x = poisoned(rng.tensor(&[7, 33], 3.0), 4);
    let y = rng.tensor(&[33], 1.0);
    for act in [Act::Gelu, Act::QuickGelu, Act::Relu, Act::LeakyRelu] {
        compare!(format!("{act:?}"), 1e-6, 1e-5, false, false, |b| {
            let xt = b.input(&x);
            let o = b.activation(&xt, act);
            read(b, &o)
        });
    }
    compare!("softmax", 1e-6, 1e-5, false, false, |b| {
        let xt = b.input(&x);
        let o = b.softmax(&xt);
        read(b, &o)
    });
    compare!("axpby", 1e-6, 1e-5, false, false, |b| {
        let (xt, yt) = (b.input(&x), b.input(&y));
        let o = b.axpby(&xt, &yt, 11.3, 1.0);
        read(b, &o)
    });
    compare!("upsample", 0.0, 0.0, false, false, |b| {
        let xt = b.input(&x);
        let x3 = b.reshape(&xt, &[1, 7, 33]);
        let o = b.upsample(&x3, 2);
        read(b, &o)
    });
    compare!("copy", 0.0, 0.0, false, false, |b| {
        let xt = b.input(&x);
        let o = b.select(&xt, strides(33, 33, 7 * 33), 1, 5, 33);
        read(b, &o)
    });
}

#[test]
fn attention_kernels() {
    // Decode (1 query, head dim 64), prefill (9 queries), head dim 32, the additive mask.
    for (batch, q_len, heads, hd, mask) in [(2, 1, 3, 64, MaskKind::Causal), (1, 9, 2, 64, MaskKind::Causal), (2, 5, 2, 32, MaskKind::None), (1, 28, 2, 32, MaskKind::Additive)] {
        let (c, kv_len) = (heads * hd, if mask == MaskKind::Additive { 28 } else { 13 });
        let mut rng = Rng::new((q_len * 10 + hd) as u64);
        let q = poisoned(rng.tensor(&[batch, q_len, c], 1.0), 5);
        let kv = poisoned(rng.tensor(&[batch, kv_len, 2 * c], 1.0), 6);
        let m = (mask == MaskKind::Additive).then(|| {
            let mut m = Tensor::zeros(&[q_len, kv_len]);
            for (i, v) in m.data.iter_mut().enumerate() {
                if i % 5 == 2 && i % (kv_len + 1) != 0 {
                    *v = f32::NEG_INFINITY;
                }
            }
            m
        });
        let spec = AttnSpec { batch, q_len, kv_len, heads, head_dim: hd, scale: 1.0 / (hd as f32).sqrt(), mask, q_pos0: kv_len - q_len };
        let spec = if mask == MaskKind::Additive { AttnSpec { q_pos0: 0, ..spec } } else { spec };
        compare!(format!("attention b{batch} q{q_len} h{heads}x{hd} {mask:?}"), 1e-5, 1e-4, false, false, |b| {
            let (qt, kvt) = (b.input(&q), b.input(&kv));
            let mt = m.as_ref().map(|m| b.constant("mask", m).unwrap());
            let o = b.attention((&qt, strides(0, c, q_len * c)), (&kvt, strides(0, 2 * c, kv_len * 2 * c)), (&kvt, strides(c, 2 * c, kv_len * 2 * c)), &spec, mt.as_ref());
            read(b, &o)
        });
    }
}

#[test]
fn gru_step() {
    let (batch, t_len, hidden) = (3, 4, 17);
    let mut rng = Rng::new(21);
    let gi = poisoned(rng.tensor(&[batch, t_len, 3 * hidden], 3.0), 7);
    let gh = poisoned(rng.tensor(&[batch, 3 * hidden], 3.0), 8);
    let h = poisoned(rng.tensor(&[batch, hidden], 1.0), 9);
    let lens = [4u32, 2, 3];
    for step in [0, 1, 3] {
        for reverse in [false, true] {
            let want = {
                let b = &mut cpu();
                let (git, ght, ht, lt) = (b.input(&gi), b.input(&gh), b.input(&h), b.input_ids(&lens));
                let y = b.gru_cell(&git, &ght, &ht, &lt, step, reverse);
                read(b, &y)
            };
            let _g = lock();
            let b = &mut gpu_backend(WeightDType::F32);
            let (git, ght, ht, lt) = (b.input(&gi), b.input(&gh), b.input(&h), b.input_ids(&lens));
            let y = b.gru_cell(&git, &ght, &ht, &lt, step, reverse);
            assert_close(&format!("gru step {step} reverse {reverse}"), &read(b, &y), &want, 2e-6, 1e-5);
        }
    }
}

/// Rows holding NaN or an infinity, or finite values whose distances overflow, get
/// `NON_FINITE_ID` from the kernel (every variant) as from the reference; the others their code.
#[test]
fn codebook_nearest_neighbour() {
    let mut rng = Rng::new(31);
    let cb = rng.tensor(&[40, 16], 1.0);
    let mut x = poisoned(rng.tensor(&[9, 16], 1.0), 10);
    x.data[8 * 16 + 3] = 3e38;
    fn ids<B: Backend>(b: &mut B, x: &Tensor, cb: &Tensor) -> Vec<u32> {
        let (cbt, xt) = (b.codebook("cb", cb).unwrap(), b.input(x));
        let o = b.nearest_code(&xt, &cbt);
        b.read_ids(&o).unwrap()
    }
    let want = ids(&mut cpu(), &x, &cb);
    let flagged = want.iter().filter(|&&i| i == attt2m::ops::NON_FINITE_ID).count();
    let poisoned_rows = (0..9).filter(|r| x.data[r * 16..(r + 1) * 16].iter().any(|v| !v.is_finite() || v.abs() > 1e30)).count();
    assert_eq!(flagged, poisoned_rows, "{want:?}");
    let _g = lock();
    for (variant, mut b) in gpu_variants(WeightDType::F32, true, false) {
        assert_eq!(ids(&mut b, &x, &cb), want, "{variant}");
    }
}
