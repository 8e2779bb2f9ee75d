//! Seeded synthetic weights generated from the schema: a whole bundle (CLIP text tower, VQ-VAE,
//! transformer, mean/std) of the released full-size shapes, or of a small config for tests.
//!
//! Values follow PyTorch's default init scale (weights and biases uniform in ±1/√fan_in),
//! LayerNorms are weight 1 / bias 0, embeddings uniform with std 0.02, sinusoidal buffers and
//! tril masks are computed exactly as the official code builds them. Each tensor draws from its
//! own stream (seed ⊕ hash of its name), so a tensor does not depend on the others.

use crate::io::bundle::{Dataset, CLIP_PREFIX};
use crate::io::schema::{expected_keys, Component, Config, ExpectedKey, ShapeTable};
use crate::io::weights::{DType, StoredTensor};
use crate::tensor::Rng;
use std::collections::BTreeMap;

/// Format tag written into bundle metadata.
pub const BUNDLE_FORMAT: &str = "attt2m-bundle/1";

fn sym(pairs: &[(&str, usize)]) -> BTreeMap<String, usize> {
    pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
}

/// The configs of a synthetic bundle, with the bundle prefix of each component.
///
/// Released (HumanML3D README + defaults): VQ width 512, code_dim 512, nb_code 512, down_t 2,
/// depth 3; transformer embed 1024, 9+9 layers, 2 cross layers, 16 heads, block 51; CLIP
/// ViT-B/32 text tower. Small: VQ width 64, code_dim 32, nb_code 64, down_t 2, depth 2;
/// transformer embed 64, 2 heads, 2+2 layers, 2 cross layers; CLIP width 64, 2 layers, 2 heads
/// (vocab and context stay 49408 / 77 so the real tokenizer works).
pub fn synth_configs(dataset: Dataset, small: bool) -> Vec<(&'static str, Config)> {
    let ch = dataset.channels();
    let (vq, tr, clip) = if small {
        (
            sym(&[
                ("width", 64),
                ("code_dim", 32),
                ("nb_code", 64),
                ("down_t", 2),
                ("stride_t", 2),
                ("depth", 2),
                ("out_channels", ch),
                ("dilation_growth_rate", 3),
            ]),
            sym(&[
                ("embed_dim", 64),
                ("clip_dim", 64),
                ("num_vq", 64),
                ("block_size", 51),
                ("num_layers", 2),
                ("num_layers_cross", 2),
                ("fc_rate", 4),
                ("n_head", 2),
                ("word_len", 77),
            ]),
            sym(&[
                ("width", 64),
                ("layers", 2),
                ("vocab", 49408),
                ("context", 77),
                ("embed_dim", 64),
                ("transformer_heads", 2),
            ]),
        )
    } else {
        (
            sym(&[
                ("width", 512),
                ("code_dim", 512),
                ("nb_code", 512),
                ("down_t", 2),
                ("stride_t", 2),
                ("depth", 3),
                ("out_channels", ch),
                ("dilation_growth_rate", 3),
            ]),
            sym(&[
                ("embed_dim", 1024),
                ("clip_dim", 512),
                ("num_vq", 512),
                ("block_size", 51),
                ("num_layers", 9),
                ("num_layers_cross", 2),
                ("fc_rate", 4),
                ("n_head", 16),
                ("word_len", 77),
            ]),
            sym(&[
                ("width", 512),
                ("layers", 12),
                ("vocab", 49408),
                ("context", 77),
                ("embed_dim", 512),
                ("transformer_heads", 8),
            ]),
        )
    };
    let mut vq = Config::new(Component::Vqvae, "official", vq);
    vq.strings.insert("dataset".into(), dataset.name().into());
    vec![
        (CLIP_PREFIX, Config::new(Component::ClipText, "openai", clip)),
        ("", vq),
        ("", Config::new(Component::Transformer, "official", tr)),
    ]
}

/// Names, dtypes and shapes of the synthetic bundle, without generating any data (so the
/// full-size layout can be checked against the schema cheaply).
pub fn synth_shapes(dataset: Dataset, small: bool) -> ShapeTable {
    let mut t = ShapeTable::new();
    for (prefix, cfg) in synth_configs(dataset, small) {
        for e in expected_keys(&cfg).expect("built-in synth config expands") {
            t.insert(
                format!("{prefix}{}", e.name),
                (if e.float { DType::F32 } else { DType::I64 }, e.shape),
            );
        }
    }
    for s in ["mean", "std"] {
        t.insert(s.into(), (DType::F32, vec![dataset.channels()]));
    }
    t
}

/// A synthetic bundle (f32): tensors and metadata (marked `synthetic`).
pub fn synth_bundle(
    dataset: Dataset,
    seed: u64,
    small: bool,
) -> (BTreeMap<String, StoredTensor>, BTreeMap<String, String>) {
    let mut tensors = BTreeMap::new();
    let mut meta = BTreeMap::new();
    for (prefix, cfg) in synth_configs(dataset, small) {
        let keys = expected_keys(&cfg).expect("built-in synth config expands");
        for e in &keys {
            let name = format!("{prefix}{}", e.name);
            tensors.insert(name.clone(), init_tensor(e, &keys, seed ^ fnv(&name)));
        }
        let cfg_json = serde_json::to_string(&cfg.symbols).expect("map of numbers");
        meta.insert(format!("config.{}", cfg.component), cfg_json);
    }
    let ch = dataset.channels();
    tensors.insert("mean".into(), StoredTensor::from_f32(&[ch], &vec![0.0; ch]));
    tensors.insert("std".into(), StoredTensor::from_f32(&[ch], &vec![1.0; ch]));
    let (n_head, heads) = if small { (2, 2) } else { (16, 8) };
    for (k, v) in [
        ("format", BUNDLE_FORMAT.to_string()),
        ("synthetic", "true".into()),
        ("seed", seed.to_string()),
        ("size", if small { "small" } else { "released" }.into()),
        ("dataset", dataset.name().into()),
        ("n_head", n_head.to_string()),
        ("transformer_heads", heads.to_string()),
        ("dilation_growth_rate", "3".into()),
        ("components", "clip_text,vqvae,transformer".into()),
    ] {
        meta.insert(k.to_string(), v);
    }
    (tensors, meta)
}

/// FNV-1a of a name: a stable per-tensor stream id.
fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// Fan-in of a weight shape: everything but the output dimension.
fn fan_in(shape: &[usize]) -> usize {
    shape.iter().skip(1).product::<usize>().max(1)
}

fn init_tensor(e: &ExpectedKey, all: &[ExpectedKey], seed: u64) -> StoredTensor {
    let n: usize = e.shape.iter().product();
    let mut rng = Rng::new(seed);
    let values: Vec<f32> = match e.init.as_str() {
        "ones" => vec![1.0; n],
        "zeros" => vec![0.0; n],
        // Uniform with std 0.02 (GPT / CLIP embedding scale): half-width 0.02·√3.
        "embed" => rng.vec(n, 0.02 * 3f32.sqrt()),
        "bias" => {
            // PyTorch bounds a Linear/Conv bias by 1/√fan_in of its weight.
            let w = e.name.strip_suffix("bias").map(|s| format!("{s}weight"));
            let fi = w
                .and_then(|w| all.iter().find(|k| k.name == w))
                .map(|k| fan_in(&k.shape))
                .unwrap_or_else(|| e.shape.first().copied().unwrap_or(1));
            rng.vec(n, 1.0 / (fi as f32).sqrt())
        }
        "sinusoidal" => sinusoidal(&e.shape),
        "tril" => tril(&e.shape),
        "arange" => {
            let v: Vec<i64> = (0..n as i64).collect();
            let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            return StoredTensor { dtype: DType::I64, shape: e.shape.clone(), bytes: bytes.into() };
        }
        _ => rng.vec(n, 1.0 / (fan_in(&e.shape) as f32).sqrt()),
    };
    StoredTensor::from_f32(&e.shape, &values)
}

/// The official interleaved table: `pe[j, 2i] = sin(j·10000^(−2i/d))`, `pe[j, 2i+1] = cos(…)`,
/// for a shape `(L, 1, d)` or `(L, d)`.
pub fn sinusoidal(shape: &[usize]) -> Vec<f32> {
    let (l, d) = (shape[0], *shape.last().expect("rank ≥ 1"));
    let mut out = vec![0f32; l * d];
    for j in 0..l {
        for c in 0..d {
            let i2 = (c - c % 2) as f64;
            let a = j as f64 * (-(10000f64.ln()) * i2 / d as f64).exp();
            out[j * d + c] = if c % 2 == 0 { a.sin() } else { a.cos() } as f32;
        }
    }
    out
}

/// `tril(ones(R, C))` for a shape ending in `(R, C)`: 1 where column ≤ row.
pub fn tril(shape: &[usize]) -> Vec<f32> {
    let (r, c) = (shape[shape.len() - 2], shape[shape.len() - 1]);
    let outer: usize = shape[..shape.len() - 2].iter().product();
    let mut out = Vec::with_capacity(outer * r * c);
    for _ in 0..outer {
        for i in 0..r {
            out.extend((0..c).map(|j| if j <= i { 1.0 } else { 0.0 }));
        }
    }
    out
}
