//! Seeded random CLIP text weights of any shape in OpenAI naming, for full-size tests and
//! benchmarks (the released weights are not shipped).

use super::ClipTextConfig;
use crate::io::weights::{StoredTensor, WeightStore};
use crate::Rng;
use std::collections::BTreeMap;

/// A store with OpenAI state_dict names; values follow CLIP's init scales loosely (weights
/// ~U(+-1/sqrt(fan_in)), small embeddings, LayerNorm gains near 1) so activations stay O(1).
/// `f16` stores the values as f16, like OpenAI's `convert_weights`.
pub fn synthetic_weights(c: &ClipTextConfig, seed: u64, f16: bool) -> WeightStore {
    let mut rng = Rng::new(seed);
    let mut t = BTreeMap::new();
    let mut put = |name: String, shape: &[usize], values: Vec<f32>| {
        let st = if f16 { StoredTensor::from_f16(shape, &values) } else { StoredTensor::from_f32(shape, &values) };
        t.insert(name, st);
    };
    let (w, m) = (c.width, c.mlp_width);
    let fan = |n: usize| 1.0 / (n as f32).sqrt();
    let gain = |rng: &mut Rng, n: usize| (0..n).map(|_| 1.0 + rng.range(-0.1, 0.1)).collect::<Vec<_>>();
    put("token_embedding.weight".into(), &[c.vocab, w], rng.vec(c.vocab * w, 0.03));
    put("positional_embedding".into(), &[c.context, w], rng.vec(c.context * w, 0.02));
    for i in 0..c.layers {
        let p = |s: &str| format!("transformer.resblocks.{i}.{s}");
        put(p("ln_1.weight"), &[w], gain(&mut rng, w));
        put(p("ln_1.bias"), &[w], rng.vec(w, 0.05));
        put(p("attn.in_proj_weight"), &[3 * w, w], rng.vec(3 * w * w, fan(w)));
        put(p("attn.in_proj_bias"), &[3 * w], rng.vec(3 * w, 0.02));
        put(p("attn.out_proj.weight"), &[w, w], rng.vec(w * w, fan(w)));
        put(p("attn.out_proj.bias"), &[w], rng.vec(w, 0.02));
        put(p("ln_2.weight"), &[w], gain(&mut rng, w));
        put(p("ln_2.bias"), &[w], rng.vec(w, 0.05));
        put(p("mlp.c_fc.weight"), &[m, w], rng.vec(m * w, fan(w)));
        put(p("mlp.c_fc.bias"), &[m], rng.vec(m, 0.02));
        put(p("mlp.c_proj.weight"), &[w, m], rng.vec(w * m, fan(m)));
        put(p("mlp.c_proj.bias"), &[w], rng.vec(w, 0.02));
    }
    put("ln_final.weight".into(), &[w], gain(&mut rng, w));
    put("ln_final.bias".into(), &[w], rng.vec(w, 0.05));
    put("text_projection".into(), &[w, c.embed_dim], rng.vec(w * c.embed_dim, fan(w)));
    let mut meta = BTreeMap::new();
    meta.insert("transformer_heads".to_string(), c.heads.to_string());
    meta.insert("seed".to_string(), seed.to_string());
    WeightStore::from_parts("<synthetic CLIP text weights>", t, meta)
}

impl ClipTextConfig {
    /// The text tower of OpenAI CLIP ViT-B/32.
    pub const VIT_B_32: ClipTextConfig =
        ClipTextConfig { vocab: 49408, context: 77, width: 512, layers: 12, heads: 8, mlp_width: 2048, embed_dim: 512 };
}
