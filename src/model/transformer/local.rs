//! Local motion-word cross-attention (`trans_base.cross_att.{c}`, class `Block_crossatt`, spec
//! §3.3): code i attends to CLIP word positions `0..=i` only (the `tril(51, 77)` mask), with no
//! positional encoding on either side.

use super::layers::{LayerNorm, Linear, Mlp};
use crate::backend::{strides, Backend};
use crate::io::weights::WeightStore;
use crate::ops::{AttnSpec, LinearOpts, MaskKind};
use crate::Result;

/// One `Block_crossatt`: `X += proj(CrossAttn(LN1 X, LN3 Wp))`, `X += MLP(LN2 X)`.
pub struct CrossBlock<B: Backend> {
    ln1: LayerNorm<B>,
    ln2: LayerNorm<B>,
    ln3: LayerNorm<B>,
    query: Linear<B>,
    /// key | value stacked: the word side is projected by one dispatch.
    key_value: Linear<B>,
    proj: Linear<B>,
    mlp: Mlp<B>,
    dim: usize,
    heads: usize,
}

/// The words' K|V of one cross block: `[batch, words, 2 dim]` (K in the first half of a row).
pub struct WordKv<'a, B: Backend> {
    pub kv: &'a B::T,
    pub batch: usize,
    pub words: usize,
}

impl<B: Backend> CrossBlock<B> {
    /// Loads `{p}.ln{1,2,3}`, `{p}.attn.{query,key,value,proj}`, `{p}.mlp.{0,2}`.
    pub fn load(b: &mut B, s: &WeightStore, p: &str, dim: usize, hidden: usize, heads: usize) -> Result<Self> {
        Ok(CrossBlock {
            ln1: LayerNorm::load(b, s, &format!("{p}.ln1"), dim)?,
            ln2: LayerNorm::load(b, s, &format!("{p}.ln2"), dim)?,
            ln3: LayerNorm::load(b, s, &format!("{p}.ln3"), dim)?,
            query: Linear::load(b, s, &format!("{p}.attn.query"), dim, dim, true)?,
            key_value: Linear::load_stacked(b, s, &[format!("{p}.attn.key"), format!("{p}.attn.value")], dim, dim)?,
            proj: Linear::load(b, s, &format!("{p}.attn.proj"), dim, dim, true)?,
            mlp: Mlp::load(b, s, &format!("{p}.mlp"), dim, hidden)?,
            dim,
            heads,
        })
    }

    /// K|V of the projected words `wp` `[batch, words, dim]`; independent of the codes, so a
    /// generation computes it once.
    pub fn word_kv(&self, b: &mut B, wp: &B::T) -> B::T {
        let h = self.ln3.forward(b, wp);
        self.key_value.forward(b, &h, LinearOpts::default(), None)
    }

    /// Updates the code embeddings `x` `[batch, n, dim]` of codes `i0..i0 + n`.
    pub fn forward(&self, b: &mut B, x: &B::T, words: &WordKv<B>, i0: usize) -> B::T {
        self.forward_inner(b, x, words, i0, false).0
    }

    /// [`CrossBlock::forward`] plus the motion-word attention weights
    /// `[batch, heads, n, words]` (the paper's attention visualisation).
    pub fn forward_with_weights(&self, b: &mut B, x: &B::T, words: &WordKv<B>, i0: usize) -> (B::T, B::T) {
        let (x, w) = self.forward_inner(b, x, words, i0, true);
        (x, w.expect("weights requested"))
    }

    fn forward_inner(&self, b: &mut B, x: &B::T, words: &WordKv<B>, i0: usize, want_weights: bool) -> (B::T, Option<B::T>) {
        let c = self.dim;
        let n = b.shape(x)[1];
        let h = self.ln1.forward(b, x);
        let q = self.query.forward(b, &h, LinearOpts::default(), None);
        let kv_bs = words.words * 2 * c;
        let spec = AttnSpec {
            batch: words.batch,
            q_len: n,
            kv_len: words.words,
            heads: self.heads,
            head_dim: c / self.heads,
            scale: 1.0 / ((c / self.heads) as f32).sqrt(),
            mask: MaskKind::Causal,
            q_pos0: i0,
        };
        let weights = want_weights.then(|| b.attention_weights((&q, strides(0, c, n * c)), (words.kv, strides(0, 2 * c, kv_bs)), &spec, None));
        let att = b.attention(
            (&q, strides(0, c, n * c)),
            (words.kv, strides(0, 2 * c, kv_bs)),
            (words.kv, strides(c, 2 * c, kv_bs)),
            &spec,
            None,
        );
        let x = self.proj.forward(b, &att, LinearOpts::default(), Some(x));
        let h = self.ln2.forward(b, &x);
        (self.mlp.forward(b, &h, &x), weights)
    }
}
