//! CLIP ViT-B/32's text tower (spec §3.1): token + positional embedding, pre-LN residual blocks
//! with causal multi-head attention and QuickGELU MLPs, `ln_final`. AttT2M uses all 77
//! `ln_final` rows as word features and the EOT row times `text_projection` as the sentence
//! feature; one recorded pass gives both, for N texts at once.

mod synthetic;
mod weights;

pub use synthetic::synthetic_weights;
pub use weights::{ClipTextConfig, BUNDLE_PREFIX};

use crate::backend::{strides, Backend};
use crate::error::{Error, Result};
use crate::io::weights::WeightStore;
use crate::ops::{Act, AttnSpec, LinearOpts, MaskKind};
use crate::reference::gather::gather_index;
use crate::Tensor;

/// LayerNorm epsilon of CLIP (torch's default, in both OpenAI's and HuggingFace's code).
pub const LN_EPS: f32 = 1e-5;

struct Block<B: Backend> {
    ln_1: (B::T, B::T),
    qkv_w: B::W,
    qkv_b: B::T,
    out_w: B::W,
    out_b: B::T,
    ln_2: (B::T, B::T),
    fc_w: B::W,
    fc_b: B::T,
    proj_w: B::W,
    proj_b: B::T,
}

/// The CLIP text tower on a backend.
pub struct ClipText<B: Backend> {
    /// Hyper-parameters read from the weights.
    pub config: ClipTextConfig,
    token_embedding: B::W,
    positional: B::T,
    blocks: Vec<Block<B>>,
    ln_final: (B::T, B::T),
    /// `[embed_dim, width]`.
    projection: B::W,
}

/// Recorded (not yet read) outputs of one pass.
pub struct ClipTextOutput<T> {
    /// `[N, context, width]`: `ln_final` at every position, not projected.
    pub word_features: T,
    /// `[N, embed_dim]`: the EOT row times `text_projection`.
    pub sentence_features: T,
}

impl<B: Backend> ClipText<B> {
    /// Uploads the text tower from OpenAI or HuggingFace names (f32/f16/bf16 stored), plain or
    /// under a bundle's `clip.` prefix. The vision tower, if present, is ignored.
    pub fn load(b: &mut B, store: &WeightStore) -> Result<Self> {
        let h = weights::load_host(store)?;
        let mut blocks = Vec::with_capacity(h.blocks.len());
        for (i, blk) in h.blocks.iter().enumerate() {
            let l = |s: &str| format!("clip.transformer.resblocks.{i}.{s}");
            blocks.push(Block {
                ln_1: (b.constant(&l("ln_1.weight"), &blk.ln_1.0)?, b.constant(&l("ln_1.bias"), &blk.ln_1.1)?),
                qkv_w: b.matrix(&l("attn.in_proj_weight"), &blk.qkv_w)?,
                qkv_b: b.constant(&l("attn.in_proj_bias"), &blk.qkv_b)?,
                out_w: b.matrix(&l("attn.out_proj.weight"), &blk.out_w)?,
                out_b: b.constant(&l("attn.out_proj.bias"), &blk.out_b)?,
                ln_2: (b.constant(&l("ln_2.weight"), &blk.ln_2.0)?, b.constant(&l("ln_2.bias"), &blk.ln_2.1)?),
                fc_w: b.matrix(&l("mlp.c_fc.weight"), &blk.fc_w)?,
                fc_b: b.constant(&l("mlp.c_fc.bias"), &blk.fc_b)?,
                proj_w: b.matrix(&l("mlp.c_proj.weight"), &blk.proj_w)?,
                proj_b: b.constant(&l("mlp.c_proj.bias"), &blk.proj_b)?,
            });
        }
        Ok(ClipText {
            config: h.config,
            token_embedding: b.matrix("clip.token_embedding.weight", &h.token_embedding)?,
            positional: b.constant("clip.positional_embedding", &h.positional)?,
            blocks,
            ln_final: (b.constant("clip.ln_final.weight", &h.ln_final.0)?, b.constant("clip.ln_final.bias", &h.ln_final.1)?),
            projection: b.matrix("clip.text_projection", &h.projection)?,
        })
    }

    /// Checks token rows and returns each row's EOT position (argmax of the ids, first on ties).
    fn eot_positions<I: AsRef<[u32]>>(&self, tokens: &[I]) -> Result<Vec<usize>> {
        let c = &self.config;
        if tokens.is_empty() {
            return Err(Error::invalid("CLIP: no texts to embed"));
        }
        // Gather maps address elements with 30 bits.
        if tokens.len() * c.context * c.width >= 1 << 30 {
            return Err(Error::invalid(format!("CLIP: {} texts are too many for one pass; split them", tokens.len())));
        }
        tokens
            .iter()
            .enumerate()
            .map(|(n, row)| {
                let row = row.as_ref();
                if row.len() != c.context {
                    return Err(Error::invalid(format!("CLIP: token row {n} has {} ids, the model takes {}", row.len(), c.context)));
                }
                if let Some(&bad) = row.iter().find(|&&id| id as usize >= c.vocab) {
                    return Err(Error::invalid(format!("CLIP: token row {n} holds id {bad}, outside the vocabulary of {}", c.vocab)));
                }
                let max = *row.iter().max().expect("context > 0");
                Ok(row.iter().position(|&id| id == max).expect("max is in the row"))
            })
            .collect()
    }

    /// Records one pass over `tokens` (N rows of `context` ids) without reading it back, so a
    /// caller can feed the features to later stages in the same pass.
    pub fn record<I: AsRef<[u32]>>(&self, b: &mut B, tokens: &[I]) -> Result<ClipTextOutput<B::T>> {
        let (mut x, eot) = self.record_input(b, tokens)?;
        for blk in &self.blocks {
            x = self.record_block(b, blk, &x, tokens.len());
        }
        Ok(self.record_output(b, &x, &eot))
    }

    /// Token and position embeddings of `tokens`, and each row's EOT position.
    fn record_input<I: AsRef<[u32]>>(&self, b: &mut B, tokens: &[I]) -> Result<(B::T, Vec<usize>)> {
        let eot = self.eot_positions(tokens)?;
        let rows = tokens.len() * self.config.context;
        let flat: Vec<u32> = tokens.iter().flat_map(|r| r.as_ref().iter().copied()).collect();
        let ids = b.input_ids(&flat);
        let x = b.embedding(&self.token_embedding, &ids, 0, rows);
        Ok((b.axpby(&x, &self.positional, 1.0, 1.0), eot))
    }

    /// One residual attention block over the `[n · context, width]` stream.
    fn record_block(&self, b: &mut B, blk: &Block<B>, x: &B::T, n: usize) -> B::T {
        let c = self.config;
        let (ctx, w) = (c.context, c.width);
        let rows = n * ctx;
        let hd = w / c.heads;
        let spec = AttnSpec {
            batch: n,
            q_len: ctx,
            kv_len: ctx,
            heads: c.heads,
            head_dim: hd,
            scale: 1.0 / (hd as f32).sqrt(),
            mask: MaskKind::Causal,
            q_pos0: 0,
        };
        // Q, K and V are column blocks of the packed [rows, 3W] projection.
        let view = |col: usize| strides(col, 3 * w, ctx * 3 * w);
        let plain = LinearOpts::default();
        let h = b.layernorm(x, &blk.ln_1.0, &blk.ln_1.1, LN_EPS);
        let qkv = b.linear(&h, &blk.qkv_w, Some(&blk.qkv_b), plain, None);
        let att = b.attention((&qkv, view(0)), (&qkv, view(w)), (&qkv, view(2 * w)), &spec, None);
        let att = b.reshape(&att, &[rows, w]);
        let x = b.linear(&att, &blk.out_w, Some(&blk.out_b), plain, Some(x));
        let h = b.layernorm(&x, &blk.ln_2.0, &blk.ln_2.1, LN_EPS);
        let h = b.linear(&h, &blk.fc_w, Some(&blk.fc_b), LinearOpts { act: Act::QuickGelu, x_relu: false }, None);
        b.linear(&h, &blk.proj_w, Some(&blk.proj_b), plain, Some(&x))
    }

    /// The final layernorm (word features) and the projected EOT rows (sentence features).
    fn record_output(&self, b: &mut B, x: &B::T, eot: &[usize]) -> ClipTextOutput<B::T> {
        let (n, ctx, w) = (eot.len(), self.config.context, self.config.width);
        let word = b.layernorm(x, &self.ln_final.0, &self.ln_final.1, LN_EPS);
        // The EOT rows of all texts in one gather, then one batched projection.
        let map: Vec<u32> = eot
            .iter()
            .enumerate()
            .flat_map(|(i, &p)| (0..w).map(move |j| gather_index(0, (i * ctx + p) * w + j)))
            .collect();
        let pooled = b.gather(&[&word], &map, &[n, w]);
        let sentence = b.linear(&pooled, &self.projection, None, LinearOpts::default(), None);
        let word = b.reshape(&word, &[n, ctx, w]);
        ClipTextOutput { word_features: word, sentence_features: sentence }
    }

    /// [`ClipText::embed`]; with `watch`, one pass per block, calling `watch(block, blocks)`
    /// after each (an error stops it): for a caller that must be able to stop within a block's
    /// time. The stream between blocks goes through the host as f32, so the result is the same.
    pub fn embed_watched<I: AsRef<[u32]>>(&self, b: &mut B, tokens: &[I], watch: Option<&mut dyn FnMut(usize, usize) -> Result<()>>) -> Result<(Tensor, Tensor)> {
        let Some(watch) = watch else { return self.embed(b, tokens) };
        let (mut x, eot) = self.record_input(b, tokens)?;
        let blocks = self.blocks.len();
        for (i, blk) in self.blocks.iter().enumerate() {
            x = self.record_block(b, blk, &x, tokens.len());
            if i + 1 < blocks {
                let t = b.read(&[&x])?.pop().expect("one output");
                watch(i, blocks)?;
                x = b.input(&t);
            }
        }
        let out = self.record_output(b, &x, &eot);
        let mut t = b.read(&[&out.word_features, &out.sentence_features])?;
        watch(blocks.saturating_sub(1), blocks)?;
        let sentence = t.pop().expect("two outputs");
        let word = t.pop().expect("two outputs");
        Ok((word, sentence))
    }

    /// Word features `[N, context, width]` and sentence features `[N, embed_dim]` of N token
    /// rows: one recorded pass, one read.
    pub fn embed<I: AsRef<[u32]>>(&self, b: &mut B, tokens: &[I]) -> Result<(Tensor, Tensor)> {
        let out = self.record(b, tokens)?;
        let mut t = b.read(&[&out.word_features, &out.sentence_features])?;
        let sentence = t.pop().expect("two outputs");
        let word = t.pop().expect("two outputs");
        Ok((word, sentence))
    }
}
