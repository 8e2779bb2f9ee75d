//! The input-texture rewrite (`Graph::fuse_texture_outputs`): where weights are textures
//! (llvmpipe), a layernorm, attention or subgroup matmul whose output only feeds a matmul writes
//! that matmul's input texture itself (`OUT_TEX`), and the copy goes. A layer in the shape of the
//! transformer's (LN, Q|K|V, attention, projection + residual, LN, FFN with GELU, FFN + residual)
//! must give the CPU reference's result with the rewrite, and must really be rewritten.
//! Tolerance: atol 2e-4 + rtol 2e-4 (f16 weights, the reference on the same rounded weights).

use crate::harness::*;
use attt2m::backend::{strides, Backend};
use attt2m::gpu::WeightDType;
use attt2m::ops::{Act, AttnSpec, LinearOpts, MaskKind};
use attt2m::{Rng, Tensor};

struct Layer {
    ln: [Tensor; 4],
    qkv: Tensor,
    proj: Tensor,
    ffn1: Tensor,
    ffn2: Tensor,
}


fn plus_one(t: Tensor) -> Tensor {
    Tensor { shape: t.shape.clone(), data: t.data.iter().map(|v| v + 1.0).collect() }
}

fn layer<B: Backend>(b: &mut B, l: &Layer, x: &Tensor, batch: usize, q_len: usize, heads: usize) -> Tensor {
    let y = record_layer(b, l, x, batch, q_len, heads);
    b.read(&[&y]).unwrap().remove(0)
}

fn record_layer<B: Backend>(b: &mut B, l: &Layer, x: &Tensor, batch: usize, q_len: usize, heads: usize) -> B::T {
    let c = x.shape[1];
    let ln: Vec<B::T> = l.ln.iter().map(|t| b.constant("ln", t).unwrap()).collect();
    let (qkv, proj, ffn1, ffn2) = (b.matrix("qkv", &l.qkv).unwrap(), b.matrix("proj", &l.proj).unwrap(), b.matrix("ffn1", &l.ffn1).unwrap(), b.matrix("ffn2", &l.ffn2).unwrap());
    let xt = b.input(x);
    let h = b.layernorm(&xt, &ln[0], &ln[1], 1e-5);
    let q = b.linear(&h, &qkv, None, LinearOpts::default(), None);
    let spec = AttnSpec { batch, q_len, kv_len: q_len, heads, head_dim: c / heads, scale: 0.125, mask: MaskKind::Causal, q_pos0: 0 };
    let at = |col: usize| strides(col, 3 * c, q_len * 3 * c);
    let a = b.attention((&q, at(0)), (&q, at(c)), (&q, at(2 * c)), &spec, None);
    let a = b.reshape(&a, &[batch * q_len, c]);
    let x1 = b.linear(&a, &proj, None, LinearOpts::default(), Some(&xt));
    let h2 = b.layernorm(&x1, &ln[2], &ln[3], 1e-5);
    let f = b.linear(&h2, &ffn1, None, LinearOpts { act: Act::Gelu, x_relu: false }, None);
    b.linear(&f, &ffn2, None, LinearOpts::default(), Some(&x1))
}

/// The allocation count and peak bytes a plan listing ends with.
fn plan_totals(plan: &str) -> (usize, u64) {
    let last = plan.lines().rev().find(|l| l.contains("allocations")).expect("plan totals");
    let num_before = |word: &str| last.split(word).next().unwrap().split_whitespace().last().unwrap().parse::<usize>().unwrap();
    (num_before(" allocations"), last.trim_end_matches(" bytes").rsplit(' ').next().unwrap().parse().unwrap())
}

#[test]
fn kernels_feeding_a_matmul_write_its_input_texture() {
    let (c, heads) = (128, 2);
    let mut rng = Rng::new(77);
    let s = 1.0 / (c as f32).sqrt();
    let l = Layer {
        ln: [plus_one(rng.tensor(&[c], 0.2)), rng.tensor(&[c], 0.1), plus_one(rng.tensor(&[c], 0.2)), rng.tensor(&[c], 0.1)],
        qkv: rng.tensor(&[3 * c, c], s).rounded_to_f16(),
        proj: rng.tensor(&[c, c], s).rounded_to_f16(),
        ffn1: rng.tensor(&[4 * c, c], s).rounded_to_f16(),
        ffn2: rng.tensor(&[c, 4 * c], 0.5 * s).rounded_to_f16(),
    };
    // One query per sequence (attention_dec, matmul_sg: 5 rows, as fewer take the wide GEMV), 3
    // (attention_sg) and 9 (matmul_sg with 16-row tiles).
    for (batch, q_len) in [(5, 1), (2, 3), (2, 9)] {
        let x = rng.tensor(&[batch * q_len, c], 1.0);
        let want = layer(&mut cpu(), &l, &x, batch, q_len, heads);
        let _g = lock();
        let mut b = gpu_backend(WeightDType::F16);
        assert!(b.gpu.textures == b.fuse_textures, "the rewrite is on wherever weights are textures");
        let got = layer(&mut b, &l, &x, batch, q_len, heads);
        assert_close(&format!("layer, batch {batch} x {q_len} queries"), &got, &want, 2e-4, 2e-4);
        if b.gpu.textures {
            // 7 kernels, of which 4 feed a matmul: ln1, attention, ln2 and ffn1 (into texture 1,
            // as it reads texture 0); no copy into a texture is left.
            assert_eq!(b.last_dispatches, 7, "batch {batch} x {q_len}: every copy into the input texture fused");
            let mut off = gpu_backend(WeightDType::F16);
            off.fuse_textures = false;
            let unfused = layer(&mut off, &l, &x, batch, q_len, heads);
            assert_eq!(off.last_dispatches, 11, "batch {batch} x {q_len} without the rewrite");
            // The temps the rewrite leaves unbound take no memory: the buffer plan shrinks.
            let mut plans = Vec::new();
            for fuse in [true, false] {
                let mut p = gpu_backend(WeightDType::F16);
                p.fuse_textures = fuse;
                let y = record_layer(&mut p, &l, &x, batch, q_len, heads);
                plans.push(plan_totals(&p.describe_plan(&[&y])));
            }
            assert!(plans[0].0 <= plans[1].0 && plans[0].1 < plans[1].1, "batch {batch} x {q_len}: plan (allocations, bytes) fused {:?}, not {:?}", plans[0], plans[1]);
            assert_close(&format!("unfused layer, batch {batch} x {q_len}"), &unfused, &want, 2e-4, 2e-4);
        }
    }
}

#[test]
fn no_rewrite_where_the_output_is_read_elsewhere_or_the_texture_is_busy() {
    // h's copy cannot go: another matmul uses the input texture between h's layernorm and h's
    // copy (writing h there early would be overwritten). h2's cannot either: h2 is read back.
    // h3's can: the control that the rewrite is on at all.
    // 6 rows: the matmuls (up to 4 take the wide GEMV, which reads no input texture).
    let (m, c) = (6, 64);
    let mut rng = Rng::new(5);
    let (g, bt) = (rng.tensor(&[c], 1.0), rng.tensor(&[c], 0.1));
    let w: Vec<Tensor> = (0..3).map(|_| rng.tensor(&[c, c], 0.1).rounded_to_f16()).collect();
    let x = rng.tensor(&[m, c], 1.0);
    fn go<B: Backend>(b: &mut B, x: &Tensor, g: &Tensor, bt: &Tensor, w: &[Tensor]) -> Vec<Tensor> {
        let (gt, btt) = (b.constant("g", g).unwrap(), b.constant("b", bt).unwrap());
        let wt: Vec<B::W> = w.iter().map(|t| b.matrix("w", t).unwrap()).collect();
        let xt = b.input(x);
        let h = b.layernorm(&xt, &gt, &btt, 1e-5);
        let y0 = b.linear(&xt, &wt[0], None, LinearOpts::default(), None);
        let y1 = b.linear(&h, &wt[1], None, LinearOpts::default(), None);
        let h2 = b.layernorm(&xt, &btt, &gt, 1e-5);
        let y2 = b.linear(&h2, &wt[2], None, LinearOpts::default(), None);
        let h3 = b.layernorm(&y2, &gt, &btt, 1e-5);
        let y3 = b.linear(&h3, &wt[1], None, LinearOpts::default(), None);
        b.read(&[&y0, &y1, &h2, &y2, &y3]).unwrap()
    }
    let want = go(&mut cpu(), &x, &g, &bt, &w);
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F16);
    let got = go(&mut b, &x, &g, &bt, &w);
    for (name, (gv, wv)) in ["y0", "y1", "h2", "y2", "y3"].iter().zip(got.iter().zip(&want)) {
        assert_close(name, gv, wv, 2e-4, 2e-4);
    }
    if b.gpu.textures {
        // 3 layernorms, 4 matmuls, and the copies of x, h and h2 (h3's is fused).
        assert_eq!(b.last_dispatches, 10);
    }
}
