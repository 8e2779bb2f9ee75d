//! The operator cases: real model sizes (`full`) or tiny ones (`quick`, for tests).

use super::{rand, repeat, Case, DynRun, Work};
use crate::backend::{strides, Backend};
use crate::gpu::WeightDType;
use crate::ops::{Act, AttnSpec, ConvOpts, ConvSpec, LinearOpts, MaskKind, RowDraw, SampleSpec, Strides};
use crate::reference::gather::gather_index;
use crate::{on_backend, Result, Tensor};

fn f16_round(t: Tensor, dtype: WeightDType) -> Tensor {
    if dtype == WeightDType::F16 { t.rounded_to_f16() } else { t }
}

fn ids_tensor(ids: Vec<u32>) -> Tensor {
    Tensor { shape: vec![ids.len()], data: ids.into_iter().map(|i| i as f32).collect() }
}

fn linear<B: Backend>(b: &mut B, x: &Tensor, w: &Tensor, bias: &Tensor, act: Act, reps: usize) -> Result<(Tensor, f64)> {
    let (wt, bt, xt) = (b.matrix("w", w)?, b.constant("b", bias)?, b.input(x));
    repeat(b, reps, |b| b.linear(&xt, &wt, Some(&bt), LinearOpts { act, x_relu: false }, None))
}

pub(crate) fn linear_case(m: usize, k: usize, n: usize, dtype: WeightDType, act: Act) -> Case {
    let x = rand(1, &[m, k], 1.0);
    let w = f16_round(rand(2, &[n, k], 1.0 / (k as f32).sqrt()), dtype);
    let bias = rand(3, &[n], 0.1);
    let gemv = m <= 8;
    let wbytes = (n * k * if dtype == WeightDType::F16 { 2 } else { 4 }) as f64;
    Case {
        op: if gemv { "gemv" } else { "matmul" },
        kernel: if gemv { "gemv" } else { "matmul" },
        shape: format!("{m}x{k} -> {n}"),
        dtype,
        atol: 1e-5 * (k as f32).sqrt(),
        rtol: 1e-4,
        work: {
            let (flops, bytes) = (2.0 * (m * n * k) as f64, wbytes + 4.0 * (m * (k + n)) as f64);
            if gemv { Work::Bytes(bytes, flops) } else { Work::Flops(flops, bytes) }
        },
        run: Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| linear(b, &x, &w, &bias, act, reps))),
    }
}

fn conv<B: Backend>(b: &mut B, x: &Tensor, w: &Tensor, bias: &Tensor, spec: ConvSpec, reps: usize) -> Result<(Tensor, f64)> {
    let (wt, bt, xt) = (b.conv_weight("w", w)?, b.constant("b", bias)?, b.input(x));
    repeat(b, reps, |b| b.conv1d(&xt, &wt, &bt, spec, ConvOpts { act: Act::Relu, x_relu: true }, None))
}

pub(crate) fn conv_case(t: usize, cin: usize, cout: usize, spec: ConvSpec, dtype: WeightDType) -> Case {
    let x = rand(4, &[1, t, cin], 1.0);
    let w = f16_round(rand(5, &[cout, cin, spec.ksize], 1.0 / ((cin * spec.ksize) as f32).sqrt()), dtype);
    let bias = rand(6, &[cout], 0.1);
    let flops = 2.0 * (spec.t_out(t) * cout * cin * spec.ksize) as f64;
    let wbytes = (cout * cin * spec.ksize * if dtype == WeightDType::F16 { 2 } else { 4 }) as f64;
    let bytes = wbytes + 4.0 * (t * cin + spec.t_out(t) * cout) as f64;
    Case {
        op: "temporal conv",
        kernel: "conv1d",
        shape: format!("{cin}->{cout} T{t} k{} s{} d{}", spec.ksize, spec.stride, spec.dil),
        dtype,
        atol: 1e-5 * ((cin * spec.ksize) as f32).sqrt(),
        rtol: 1e-4,
        work: Work::Flops(flops, bytes),
        run: Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| conv(b, &x, &w, &bias, spec, reps))),
    }
}

fn layernorm<B: Backend>(b: &mut B, x: &Tensor, g: &Tensor, bt: &Tensor, reps: usize) -> Result<(Tensor, f64)> {
    let (g, bt, xt) = (b.constant("g", g)?, b.constant("b", bt)?, b.input(x));
    repeat(b, reps, |b| b.layernorm(&xt, &g, &bt, 1e-5))
}

pub(crate) fn layernorm_case(rows: usize, c: usize) -> Case {
    let (x, g, bt) = (rand(7, &[rows, c], 2.0), rand(8, &[c], 1.0), rand(9, &[c], 1.0));
    Case {
        op: "layernorm",
        kernel: "layernorm",
        shape: format!("{rows}x{c}"),
        dtype: WeightDType::F32,
        atol: 1e-5,
        rtol: 1e-5,
        work: Work::Bytes(8.0 * (rows * c) as f64, 8.0 * (rows * c) as f64),
        run: Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| layernorm(b, &x, &g, &bt, reps))),
    }
}

#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
fn attention<B: Backend>(b: &mut B, q: &Tensor, kv: &Tensor, qs: Strides, ks: Strides, vs: Strides, spec: AttnSpec, mask: &Option<Tensor>, reps: usize) -> Result<(Tensor, f64)> {
    let (qt, kvt) = (b.input(q), b.input(kv));
    let mt = match mask {
        Some(m) => Some(b.constant("mask", m)?),
        None => None,
    };
    repeat(b, reps, |b| b.attention((&qt, qs), (&kvt, ks), (&kvt, vs), &spec, mt.as_ref()))
}

pub(crate) fn attention_case(name: &str, spec: AttnSpec, kv_rows: usize) -> Case {
    let c = spec.heads * spec.head_dim;
    let (q, kv) = attention_inputs(&spec, kv_rows);
    let mask = (spec.mask == MaskKind::Additive).then(|| {
        let mut m = Tensor::zeros(&[spec.q_len, spec.kv_len]);
        for (i, v) in m.data.iter_mut().enumerate() {
            if i % 3 == 1 && i % (spec.kv_len + 1) != 0 {
                *v = -1e20;
            }
        }
        m
    });
    let (qs, ks, vs) = (strides(0, c, spec.q_len * c), strides(0, 2 * c, kv_rows * 2 * c), strides(c, 2 * c, kv_rows * 2 * c));
    attention_like("attention", name, &spec, Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| attention(b, &q, &kv, qs, ks, vs, spec, &mask, reps))))
}

/// The random q `[batch, q_len, c]` and packed K|V `[batch, kv_rows, 2c]` of an attention case.
fn attention_inputs(spec: &AttnSpec, kv_rows: usize) -> (Tensor, Tensor) {
    let c = spec.heads * spec.head_dim;
    (rand(10, &[spec.batch, spec.q_len, c], 1.0), rand(11, &[spec.batch, kv_rows, 2 * c], 1.0))
}

/// An attention-shaped case: its shape text, tolerance and FLOP count from `spec`.
/// `name`: the attention ("body-part", "clip", "cross", "decode", "cross decode", "prefill") as
/// the model's operator and its variant.
fn attention_like(kernel: &'static str, name: &str, spec: &AttnSpec, run: super::CaseRun) -> Case {
    let flops = 4.0 * (spec.batch * spec.heads * spec.q_len * spec.kv_len * spec.head_dim) as f64;
    let c = (spec.heads * spec.head_dim) as f64;
    let bytes = 4.0 * spec.batch as f64 * c * (2.0 * spec.q_len as f64 + 2.0 * spec.kv_len as f64);
    let (op, variant) = match name {
        "body-part" => ("body-part attention", ""),
        "clip" => ("causal self-attention", "CLIP "),
        "cross" => ("cross-attention", "prefill "),
        "cross decode" => ("cross-attention", "decode "),
        "decode" => ("causal self-attention", "decode "),
        "prefill" => ("causal self-attention", "prefill "),
        other => panic!("no attention case `{other}`"),
    };
    let cache = if kernel == "kv attention" { "KV cache " } else { "" };
    Case {
        op,
        kernel,
        shape: format!("{variant}{cache}b{} q{} kv{} h{}x{}", spec.batch, spec.q_len, spec.kv_len, spec.heads, spec.head_dim),
        dtype: WeightDType::F32,
        atol: 1e-5,
        rtol: 1e-4,
        work: Work::Flops(flops, bytes),
        run,
    }
}

/// Attention over a KV cache from `Backend::kv_cache` (a texture in the texture variant), filled
/// once before the timed repetitions.
fn kv_attention<B: Backend>(b: &mut B, q: &Tensor, kv: &Tensor, spec: AttnSpec, reps: usize) -> Result<(Tensor, f64)> {
    let (batch, rows, c2) = (kv.shape[0], kv.shape[1], kv.shape[2]);
    let s = |off| strides(off, c2, rows * c2);
    let cache = b.kv_cache("kv", &kv.shape, spec.head_dim)?;
    let (qt, kvt) = (b.input(q), b.input(kv));
    b.copy_into(&kvt, s(0), &cache, s(0), batch, rows, c2);
    let qs = strides(0, c2 / 2, spec.q_len * c2 / 2);
    repeat(b, reps, |b| b.attention((&qt, qs), (&cache, s(0)), (&cache, s(c2 / 2)), &spec, None))
}

pub(crate) fn kv_attention_case(name: &str, spec: AttnSpec, kv_rows: usize) -> Case {
    let (q, kv) = attention_inputs(&spec, kv_rows);
    attention_like("kv attention", name, &spec, Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| kv_attention(b, &q, &kv, spec, reps))))
}

fn unary<B: Backend>(b: &mut B, which: &str, x: &Tensor, y: &Tensor, reps: usize) -> Result<(Tensor, f64)> {
    let (xt, yt) = (b.input(x), b.input(y));
    match which {
        "GELU" => repeat(b, reps, |b| b.activation(&xt, Act::Gelu)),
        "QuickGELU" => repeat(b, reps, |b| b.activation(&xt, Act::QuickGelu)),
        "ReLU" => repeat(b, reps, |b| b.activation(&xt, Act::Relu)),
        "LeakyReLU" => repeat(b, reps, |b| b.activation(&xt, Act::LeakyRelu)),
        "softmax" => repeat(b, reps, |b| b.softmax(&xt)),
        "elementwise" => repeat(b, reps, |b| b.axpby(&xt, &yt, 11.3, 1.0)),
        "upsample" => {
            let x3 = b.reshape(&xt, &[1, x.shape[0], x.shape[1]]);
            repeat(b, reps, |b| b.upsample(&x3, 2))
        }
        "copy" => {
            let n = x.numel();
            repeat(b, reps, |b| b.select(&xt, strides(0, n, n), 1, 1, n))
        }
        _ => unreachable!(),
    }
}

fn unary_case(op: &'static str, rows: usize, c: usize, bytes_per: f64) -> Case {
    let (x, y) = (rand(12, &[rows, c], 3.0), rand(13, &[c], 1.0));
    // The activations share one kernel.
    let kernel = if matches!(op, "GELU" | "QuickGELU" | "ReLU" | "LeakyReLU") { "activation" } else { op };
    Case {
        op,
        kernel,
        shape: format!("{rows}x{c}"),
        dtype: WeightDType::F32,
        atol: 1e-6,
        rtol: 1e-5,
        // About one operation per element moved (activations count a few; the roof is memory's).
        work: Work::Bytes(bytes_per * (rows * c) as f64, 2.0 * (rows * c) as f64),
        run: Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| unary(b, op, &x, &y, reps))),
    }
}

fn gru<B: Backend>(b: &mut B, gi: &Tensor, gh: &Tensor, h: &Tensor, lens: &[u32], reps: usize) -> Result<(Tensor, f64)> {
    let (git, ght, ht, lt) = (b.input(gi), b.input(gh), b.input(h), b.input_ids(lens));
    let step = (*lens.iter().min().unwrap_or(&1) as usize).saturating_sub(1);
    repeat(b, reps, |b| b.gru_cell(&git, &ght, &ht, &lt, step, true))
}

/// One step of a GRU direction (the evaluator's text and motion encoders) over `batch` packed
/// sequences of up to `t` steps.
fn gru_case(batch: usize, t: usize, hidden: usize) -> Case {
    let (gi, gh, h) = (rand(23, &[batch, t, 3 * hidden], 3.0), rand(24, &[batch, 3 * hidden], 3.0), rand(25, &[batch, hidden], 1.0));
    let mut rng = crate::Rng::new(26);
    let lens: Vec<u32> = (0..batch).map(|_| 1 + rng.below(t) as u32).collect();
    Case {
        op: "GRU step",
        kernel: "gru",
        shape: format!("b{batch} t{t} h{hidden}"),
        dtype: WeightDType::F32,
        atol: 2e-6,
        rtol: 1e-5,
        work: Work::Bytes(4.0 * (8 * batch * hidden) as f64, 20.0 * (batch * hidden) as f64),
        run: Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| gru(b, &gi, &gh, &h, &lens, reps))),
    }
}

fn indexing<B: Backend>(b: &mut B, which: &str, x: &Tensor, table: &Tensor, map: &[u32], reps: usize) -> Result<(Tensor, f64)> {
    let xt = b.input(x);
    match which {
        "gather" => repeat(b, reps, |b| b.gather(&[&xt], map, &[map.len()])),
        "embedding" => {
            let tw = b.matrix("table", table)?;
            let ids = b.input_ids(map);
            repeat(b, reps, |b| b.embedding(&tw, &ids, 0, map.len()))
        }
        "codebook" => {
            let cb = b.codebook("codebook", table)?;
            let ids = {
                let t = std::time::Instant::now();
                let mut last = b.nearest_code(&xt, &cb);
                for _ in 1..reps {
                    last = b.nearest_code(&xt, &cb);
                }
                let ids = b.read_ids(&last)?;
                (ids_tensor(ids), t.elapsed().as_secs_f64())
            };
            Ok(ids)
        }
        "sample" => {
            let rows = x.shape[0];
            let vocab = x.shape[1];
            let t = std::time::Instant::now();
            let draw = RowDraw { seed: 7, min_tokens: u32::MAX, ..RowDraw::default() };
            let spec = SampleSpec::same(rows, draw, 3, Some(vocab as u32 - 1));
            let mut last = b.sample(&xt, rows, vocab, 0, vocab, &spec);
            for _ in 1..reps {
                last = b.sample(&xt, rows, vocab, 0, vocab, &spec);
            }
            let ids = b.read_ids(&last)?;
            Ok((ids_tensor(ids), t.elapsed().as_secs_f64()))
        }
        _ => unreachable!(),
    }
}

fn indexing_case(op: &'static str, x: Tensor, table: Tensor, map: Vec<u32>, shape: String, work: Work) -> Case {
    Case {
        op: if op == "codebook" { "codebook nearest-neighbour" } else { op },
        kernel: op,
        shape,
        dtype: WeightDType::F32,
        atol: 0.0,
        rtol: 0.0,
        work,
        run: Box::new(move |r: &mut dyn DynRun, reps| on_backend!(r, |b| indexing(b, op, &x, &table, &map, reps))),
    }
}

fn codebook_case(rows: usize, dim: usize, codes: usize) -> Case {
    let cb = rand(14, &[codes, dim], 1.0);
    let mut rng = crate::Rng::new(15);
    let mut x = Tensor::zeros(&[rows, dim]);
    for r in 0..rows {
        let k = rng.below(codes);
        for d in 0..dim {
            x.data[r * dim + d] = cb.data[k * dim + d] + rng.range(-0.05, 0.05);
        }
    }
    indexing_case("codebook", x, cb, vec![], format!("{rows}x{dim} of {codes}"), Work::Flops(3.0 * (rows * dim * codes) as f64, 4.0 * ((rows + codes) * dim + rows) as f64))
}

pub(crate) fn spec(ksize: usize, stride: usize, pad: usize, dil: usize) -> ConvSpec {
    ConvSpec { ksize, stride, pad, dil, up: 1 }
}

pub(crate) fn att(batch: usize, q_len: usize, kv_len: usize, heads: usize, hd: usize, mask: MaskKind, q_pos0: usize) -> AttnSpec {
    AttnSpec { batch, q_len, kv_len, heads, head_dim: hd, scale: 1.0 / (hd as f32).sqrt(), mask, q_pos0 }
}

/// Every operator at the released model's sizes.
pub fn full() -> Vec<Case> {
    use WeightDType::{F16, F32};
    let mut v = vec![
        linear_case(77, 512, 2048, F32, Act::QuickGelu),
        linear_case(512, 512, 512, F32, Act::None),
        linear_case(51, 1024, 1024, F32, Act::None),
        linear_case(1, 1024, 4096, F32, Act::Gelu),
        linear_case(1, 1024, 4096, F16, Act::Gelu),
        linear_case(1, 4096, 1024, F32, Act::None),
        linear_case(1, 4096, 1024, F16, Act::None),
        // A small batch's decode step: the wide GEMV's passes of 2 and 4 rows.
        linear_case(2, 1024, 4096, F16, Act::Gelu),
        linear_case(3, 4096, 1024, F16, Act::None),
        linear_case(8, 1024, 4096, F16, Act::Gelu),
        conv_case(200, 512, 512, spec(3, 1, 9, 9), F32),
        conv_case(200, 512, 512, spec(3, 1, 9, 9), F16),
        conv_case(64, 640, 512, spec(4, 2, 1, 1), F32),
        conv_case(196, 259, 512, spec(4, 2, 1, 1), F32),
        layernorm_case(77, 512),
        layernorm_case(51, 1024),
        layernorm_case(1, 1024),
        layernorm_case(8, 1024),
        attention_case("body-part", att(196, 28, 28, 4, 32, MaskKind::Additive, 0), 28),
        attention_case("clip", att(1, 77, 77, 8, 64, MaskKind::Causal, 0), 77),
        attention_case("cross", att(1, 50, 77, 16, 64, MaskKind::Causal, 0), 77),
        attention_case("decode", att(1, 1, 51, 16, 64, MaskKind::Causal, 50), 51),
        attention_case("decode", att(8, 1, 51, 16, 64, MaskKind::Causal, 50), 51),
        attention_case("cross decode", att(8, 1, 77, 16, 64, MaskKind::Causal, 49), 77),
        kv_attention_case("decode", att(1, 1, 51, 16, 64, MaskKind::Causal, 50), 51),
        kv_attention_case("decode", att(8, 1, 51, 16, 64, MaskKind::Causal, 50), 51),
        kv_attention_case("prefill", att(8, 12, 12, 16, 64, MaskKind::Causal, 0), 51),
        kv_attention_case("cross decode", att(8, 1, 77, 16, 64, MaskKind::Causal, 49), 77),
        unary_case("GELU", 51, 4096, 8.0),
        unary_case("QuickGELU", 77, 2048, 8.0),
        unary_case("ReLU", 49, 512, 8.0),
        unary_case("LeakyReLU", 64, 1024, 8.0),
        gru_case(64, 49, 1024),
        gru_case(32, 22, 512),
        unary_case("softmax", 8, 513, 8.0),
        unary_case("elementwise", 196 * 23, 128, 12.0),
        unary_case("upsample", 100, 512, 12.0),
        unary_case("copy", 4096, 1024, 8.0),
        codebook_case(49, 512, 512),
    ];
    let mut rng = crate::Rng::new(16);
    let frames = 196;
    let map: Vec<u32> = (0..frames * 23 * 12).map(|_| gather_index(0, rng.below(frames * 263))).collect();
    let n = map.len();
    v.push(indexing_case("gather", rand(17, &[frames, 263], 1.0), Tensor::zeros(&[1, 1]), map, format!("{frames}x263 -> {frames}x23x12"), Work::Bytes(12.0 * n as f64, 0.0)));
    let ids: Vec<u32> = (0..51).map(|_| rng.below(514) as u32).collect();
    v.push(indexing_case("embedding", Tensor::zeros(&[1]), rand(18, &[514, 1024], 1.0), ids, "51 of 514x1024".into(), Work::Bytes(8.0 * 51.0 * 1024.0, 0.0)));
    v.push(indexing_case("sample", rand(19, &[8, 513], 3.0), Tensor::zeros(&[1, 1]), vec![], "8x513".into(), Work::Bytes(4.0 * 8.0 * 513.0 * 3.0, 3.0 * 8.0 * 513.0)));
    v
}

/// The same operators at tiny sizes (seconds on lavapipe; used by tests).
pub fn quick() -> Vec<Case> {
    use WeightDType::{F16, F32};
    let mut rng = crate::Rng::new(20);
    let map: Vec<u32> = (0..300).map(|_| gather_index(0, rng.below(7 * 26))).collect();
    vec![
        linear_case(13, 37, 29, F32, Act::QuickGelu),
        linear_case(1, 67, 131, F16, Act::Gelu),
        conv_case(17, 13, 11, spec(3, 1, 3, 3), F32),
        layernorm_case(7, 129),
        attention_case("body-part", att(3, 28, 28, 4, 8, MaskKind::Additive, 0), 28),
        attention_case("cross", att(2, 3, 7, 2, 8, MaskKind::Causal, 0), 7),
        attention_case("decode", att(2, 1, 9, 3, 16, MaskKind::Causal, 8), 9),
        kv_attention_case("decode", att(2, 1, 9, 3, 64, MaskKind::Causal, 8), 9),
        unary_case("GELU", 3, 50, 8.0),
        unary_case("QuickGELU", 5, 7, 8.0),
        unary_case("ReLU", 2, 9, 8.0),
        unary_case("LeakyReLU", 3, 11, 8.0),
        gru_case(3, 5, 13),
        unary_case("softmax", 3, 17, 8.0),
        unary_case("copy", 7, 33, 8.0),
        codebook_case(5, 12, 31),
        indexing_case("gather", rand(21, &[7, 26], 1.0), Tensor::zeros(&[1, 1]), map, "7x26 -> 300".into(), Work::Bytes(3600.0, 0.0)),
        indexing_case("sample", rand(22, &[3, 41], 3.0), Tensor::zeros(&[1, 1]), vec![], "3x41".into(), Work::Bytes(500.0, 3.0 * 3.0 * 41.0)),
    ]
}

/// The copy-bandwidth probe: the engine's WGSL copy kernel (row selection, state writes), 32 MiB.
pub fn copy_probe() -> Case {
    unary_case("copy", 8192, 1024, 8.0)
}
