//! Global conditional causal self-attention (`trans_base.blocks.*`, `trans_head.blocks.*`, the
//! T2M-GPT backbone, spec §3.4): pre-LN GPT blocks over `[sentence token, codes]`.

use super::layers::{LayerNorm, Linear, Mlp};
use crate::backend::{strides, Backend};
use crate::io::weights::WeightStore;
use crate::ops::{AttnSpec, LinearOpts, MaskKind};
use crate::Result;

/// One GPT `Block`: `x += proj(CausalAttn(LN1 x))`, `x += MLP(LN2 x)`.
pub struct GptBlock<B: Backend> {
    ln1: LayerNorm<B>,
    ln2: LayerNorm<B>,
    /// query | key | value stacked into one `[3C, C]` matrix: one dispatch per step.
    qkv: Linear<B>,
    proj: Linear<B>,
    mlp: Mlp<B>,
    dim: usize,
    heads: usize,
}

/// Where a block's keys and values live.
pub enum KvSource<'a, B: Backend> {
    /// Only the rows of this pass (full recompute from position 0).
    Pass,
    /// A persistent `[batch, block_size, 2C]` cache (K | V per row); the new rows are written
    /// at their positions first.
    Cache { kv: &'a B::T, block_size: usize },
}

impl<B: Backend> GptBlock<B> {
    /// Loads `{p}.ln{1,2}`, `{p}.attn.{query,key,value,proj}`, `{p}.mlp.{0,2}`.
    pub fn load(b: &mut B, s: &WeightStore, p: &str, dim: usize, hidden: usize, heads: usize) -> Result<Self> {
        let qkv = ["query", "key", "value"].map(|n| format!("{p}.attn.{n}"));
        Ok(GptBlock {
            ln1: LayerNorm::load(b, s, &format!("{p}.ln1"), dim)?,
            ln2: LayerNorm::load(b, s, &format!("{p}.ln2"), dim)?,
            qkv: Linear::load_stacked(b, s, &qkv, dim, dim)?,
            proj: Linear::load(b, s, &format!("{p}.attn.proj"), dim, dim, true)?,
            mlp: Mlp::load(b, s, &format!("{p}.mlp"), dim, hidden)?,
            dim,
            heads,
        })
    }

    /// Runs rows at positions `pos0..pos0 + n` of `x` `[batch, n, C]`.
    pub fn forward(&self, b: &mut B, x: &B::T, pos0: usize, kv: &KvSource<B>) -> B::T {
        let c = self.dim;
        let sh = b.shape(x);
        let (batch, n) = (sh[0], sh[1]);
        let h = self.ln1.forward(b, x);
        let spec = AttnSpec {
            batch,
            q_len: n,
            kv_len: pos0 + n,
            heads: self.heads,
            head_dim: c / self.heads,
            scale: 1.0 / ((c / self.heads) as f32).sqrt(),
            mask: MaskKind::Causal,
            q_pos0: pos0,
        };
        let att = match kv {
            KvSource::Pass => {
                assert_eq!(pos0, 0, "a pass without a cache starts at position 0");
                let qkv = self.qkv.forward(b, &h, LinearOpts::default(), None);
                let q = (&qkv, strides(0, 3 * c, n * 3 * c));
                b.attention(q, (&qkv, strides(c, 3 * c, n * 3 * c)), (&qkv, strides(2 * c, 3 * c, n * 3 * c)), &spec, None)
            }
            KvSource::Cache { kv, block_size } => {
                // Q into a pass tensor, K|V of the new rows straight into the cache at their positions.
                let bs = block_size * 2 * c;
                let q = b.linear_split(&h, &self.qkv.w, self.qkv.b.as_ref(), LinearOpts::default(), c, kv, strides(pos0 * 2 * c, 2 * c, bs));
                b.attention((&q, strides(0, c, n * c)), (kv, strides(0, 2 * c, bs)), (kv, strides(c, 2 * c, bs)), &spec, None)
            }
        };
        let x = self.proj.forward(b, &att, LinearOpts::default(), Some(x));
        let h = self.ln2.forward(b, &x);
        self.mlp.forward(b, &h, &x)
    }
}
