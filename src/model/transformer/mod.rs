//! The global-local attention transformer (`Text2Motion_Cross_Transformer`, spec §3.2–§3.4):
//! code embeddings refined by local motion-word cross-attention, then `[sentence token, codes]`
//! plus the sinusoidal table through the GPT blocks of `trans_base` and `trans_head`, `ln_f`,
//! and the bias-free `head` over the codes and END.
//!
//! Two ways to run it: [`Transformer::forward_full`] recomputes every row (the official
//! `forward`), and a [`Decoder`] keeps per-layer K/V caches so generating k codes costs one
//! single-row pass per code. Both give the same logits (the model is causal, spec §9).

pub mod config;
pub mod global;
pub mod layers;
pub mod local;
pub mod synthetic;

pub use config::TransformerConfig;

use crate::backend::{strides, Backend};
use crate::io::weights::WeightStore;
use crate::ops::LinearOpts;
use crate::reference::gather::gather_index;
use crate::{Error, Result, Tensor};
use global::{GptBlock, KvSource};
use layers::{LayerNorm, Linear};
use local::{CrossBlock, WordKv};

/// The transformer's parameters on a backend.
pub struct Transformer<B: Backend> {
    /// Sizes read from the weights.
    pub config: TransformerConfig,
    tok_emb: B::W,
    tok_rows: usize,
    word_emb: Linear<B>,
    cond_emb: Linear<B>,
    /// `[block_size, C]` sinusoidal table.
    pos_embed: B::T,
    cross: Vec<CrossBlock<B>>,
    /// `trans_base.blocks` then `trans_head.blocks`.
    blocks: Vec<GptBlock<B>>,
    ln_f: LayerNorm<B>,
    head: Linear<B>,
}

/// CLIP conditioning of a batch as backend tensors.
pub struct Conditioning<'a, B: Backend> {
    /// Word features `[batch, words, clip_dim]`.
    pub word: &'a B::T,
    /// Sentence features `[batch, clip_dim]`.
    pub sentence: &'a B::T,
}

impl<B: Backend> Transformer<B> {
    /// Loads a state_dict with the official key names (no prefix).
    pub fn load(b: &mut B, s: &WeightStore) -> Result<Self> {
        let cfg = TransformerConfig::from_store(s)?;
        let (c, clip) = (cfg.embed_dim, cfg.clip_dim);
        let hidden = c * cfg.fc_rate;
        let tok = s.f32("trans_base.tok_emb.weight")?;
        let tok_rows = tok.shape[0];
        let pe = if s.contains("trans_base.pos_embed.embed") {
            s.f32_shaped("trans_base.pos_embed.embed", &[cfg.block_size, 1, c])?.reshape(&[cfg.block_size, c])?
        } else {
            Tensor::new(vec![cfg.block_size, c], config::sinusoidal_table(cfg.block_size, c))?
        };
        let cross = (0..cfg.num_layers_cross)
            .map(|i| CrossBlock::load(b, s, &format!("trans_base.cross_att.{i}"), c, hidden, cfg.n_head))
            .collect::<Result<Vec<_>>>()?;
        let mut blocks = Vec::with_capacity(cfg.num_layers());
        for (trunk, n) in [("trans_base", cfg.num_layers_base), ("trans_head", cfg.num_layers_head)] {
            for i in 0..n {
                blocks.push(GptBlock::load(b, s, &format!("{trunk}.blocks.{i}"), c, hidden, cfg.n_head)?);
            }
        }
        Ok(Transformer {
            tok_emb: b.matrix("trans_base.tok_emb.weight", &tok)?,
            tok_rows,
            word_emb: Linear::load(b, s, "trans_base.word_emb", c, clip, true)?,
            cond_emb: Linear::load(b, s, "trans_base.cond_emb", c, clip, true)?,
            pos_embed: b.constant("trans_base.pos_embed.embed", &pe)?,
            cross,
            blocks,
            ln_f: LayerNorm::load(b, s, "trans_head.ln_f", c)?,
            head: Linear::load(b, s, "trans_head.head", cfg.classes(), c, false)?,
            config: cfg,
        })
    }

    /// Logits of every row for the prefix `ids` by full recompute, as the official `forward`.
    /// `word` is `[words, clip]` or `[batch, words, clip]`, `sentence` `[clip]` or `[batch,
    /// clip]`, `ids` the `batch * k` codes, batch-major. Returns `[k + 1, classes]` for
    /// unbatched input, else `[batch, k + 1, classes]`.
    pub fn forward_full(&self, b: &mut B, word: &Tensor, sentence: &Tensor, ids: &[u32]) -> Result<Tensor> {
        let (batch, words) = self.check_features(word, sentence)?;
        if !ids.len().is_multiple_of(batch) {
            return Err(Error::invalid(format!("{} ids do not split over a batch of {batch}", ids.len())));
        }
        let k = ids.len() / batch;
        self.check_ids(ids, k + 1)?;
        let wt = b.input(&word.clone().reshape(&[batch, words, self.config.clip_dim])?);
        let st = b.input(&sentence.clone().reshape(&[batch, self.config.clip_dim])?);
        let wp = self.word_emb.forward(b, &wt, LinearOpts::default(), None);
        let word_kv: Vec<B::T> = self.cross.iter().map(|blk| blk.word_kv(b, &wp)).collect();
        let kv: Vec<KvSource<B>> = self.blocks.iter().map(|_| KvSource::Pass).collect();
        let logits = self.record(b, &word_kv, words, Some(&st), Codes::Host(ids), batch, 0, &kv, true);
        let mut out = b.read(&[&logits])?.remove(0);
        if word.shape.len() == 2 {
            out = out.reshape(&[k + 1, self.config.classes()])?;
        }
        Ok(out)
    }

    /// The motion-word cross-attention weights of the codes `ids` for one text (`word`
    /// `[words, clip]`): one `[k, words]` map per cross block, averaged over heads. Code i only
    /// sees words `0..=i` (the official mask), so the rest of its row is zero.
    pub fn cross_attention_maps(&self, b: &mut B, word: &Tensor, ids: &[u32]) -> Result<Vec<Tensor>> {
        let sentence = Tensor::zeros(&[self.config.clip_dim]);
        let (_, words) = self.check_features(word, &sentence)?;
        let k = ids.len();
        if k == 0 {
            return Err(Error::invalid("no codes to draw attention for"));
        }
        self.check_ids(ids, k + 1)?;
        let c = self.config.embed_dim;
        let wt = b.input(&word.clone().reshape(&[1, words, self.config.clip_dim])?);
        let wp = self.word_emb.forward(b, &wt, LinearOpts::default(), None);
        let idt = b.input_ids(ids);
        let e = b.embedding(&self.tok_emb, &idt, 0, k);
        let mut x = b.reshape(&e, &[1, k, c]);
        let mut maps = Vec::with_capacity(self.cross.len());
        for blk in &self.cross {
            let kv = blk.word_kv(b, &wp);
            let (nx, w) = blk.forward_with_weights(b, &x, &WordKv { kv: &kv, batch: 1, words }, 0);
            x = nx;
            maps.push(w);
        }
        let refs: Vec<&B::T> = maps.iter().collect();
        let got = b.read(&refs)?;
        got.into_iter()
            .map(|w| {
                let heads = w.shape[1];
                let mut avg = vec![0f32; k * words];
                for h in 0..heads {
                    for (i, v) in avg.iter_mut().enumerate() {
                        *v += w.data[h * k * words + i] / heads as f32;
                    }
                }
                Tensor::new(vec![k, words], avg)
            })
            .collect()
    }

    /// Validates host features; returns `(batch, words)`.
    pub fn check_features(&self, word: &Tensor, sentence: &Tensor) -> Result<(usize, usize)> {
        let clip = self.config.clip_dim;
        let (batch, words) = match word.shape.as_slice() {
            &[w, c] if c == clip => (1, w),
            &[bt, w, c] if c == clip => (bt, w),
            s => return Err(Error::invalid(format!("word features: expected shape [words, {clip}] or [batch, words, {clip}], got {s:?}"))),
        };
        let ok = match *sentence.shape.as_slice() {
            [c] => c == clip && batch == 1,
            [bt, c] => c == clip && bt == batch,
            _ => false,
        };
        if !ok {
            return Err(Error::invalid(format!(
                "sentence feature: expected shape [{clip}] or [{batch}, {clip}] to match word features {:?}, got {:?}",
                word.shape, sentence.shape
            )));
        }
        if let Some(n) = self.config.word_positions.filter(|&n| n != words) {
            return Err(Error::invalid(format!("word features: the checkpoint's word mask expects {n} positions, got {words} (shape {:?})", word.shape)));
        }
        if batch == 0 || words == 0 {
            return Err(Error::invalid(format!("word features: empty shape {:?}", word.shape)));
        }
        for (name, t) in [("word features", word), ("sentence feature", sentence)] {
            if let Some(i) = t.data.iter().position(|v| !v.is_finite()) {
                return Err(Error::invalid(format!("{name}: non-finite value {} at element {i}", t.data[i])));
            }
        }
        Ok((batch, words))
    }

    fn check_ids(&self, ids: &[u32], rows: usize) -> Result<()> {
        if rows > self.config.block_size {
            return Err(Error::invalid(format!("{rows} sequence rows exceed block_size {}", self.config.block_size)));
        }
        if let Some(&bad) = ids.iter().find(|&&i| i as usize >= self.tok_rows) {
            return Err(Error::invalid(format!("code id {bad} is outside tok_emb (0..{})", self.tok_rows)));
        }
        Ok(())
    }

    /// A decoder with caches for `batch` sequences conditioned on `words` word positions.
    pub fn decoder(&self, b: &mut B, batch: usize, words: usize) -> Result<Decoder<B>> {
        let c = self.config.embed_dim;
        let word_kv = (0..self.cross.len())
            .map(|i| b.kv_cache(&format!("cross {i} word kv"), &[batch, words, 2 * c], c / self.config.n_head))
            .collect::<Result<Vec<_>>>()?;
        let kv = (0..self.blocks.len())
            .map(|i| b.kv_cache(&format!("block {i} kv cache"), &[batch, self.config.block_size, 2 * c], c / self.config.n_head))
            .collect::<Result<Vec<_>>>()?;
        Ok(Decoder { batch, words, word_kv, kv, len: 0 })
    }

    /// Records rows `pos0..pos0 + n` of a batch: the sentence token first when `sentence` is
    /// given (then `pos0 == 0`), then the codes `ids` (`batch * k`, batch-major). Returns the
    /// logits `[batch, n or 1, classes]` of every row or only the last.
    #[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
    fn record(&self, b: &mut B, word_kv: &[B::T], words: usize, sentence: Option<&B::T>, ids: Codes<B>, batch: usize, pos0: usize, kv: &[KvSource<B>], all_rows: bool) -> B::T {
        let c = self.config.embed_dim;
        let k = match ids {
            Codes::Host(ids) => ids.len() / batch,
            Codes::Device(t) => b.shape(t)[0] / batch,
        };
        let codes = (k > 0).then(|| {
            let idt = match ids {
                Codes::Host(ids) => b.input_ids(ids),
                Codes::Device(t) => t.clone(),
            };
            let e = b.embedding(&self.tok_emb, &idt, 0, batch * k);
            let mut x = b.reshape(&e, &[batch, k, c]);
            // Code i0 sits at sequence position i0 + 1 (the sentence token is position 0).
            let i0 = if sentence.is_some() { 0 } else { pos0 - 1 };
            for (blk, wkv) in self.cross.iter().zip(word_kv) {
                x = blk.forward(b, &x, &WordKv { kv: wkv, batch, words }, i0);
            }
            x
        });
        let cond = sentence.map(|s| {
            let e = self.cond_emb.forward(b, s, LinearOpts::default(), None);
            b.reshape(&e, &[batch, 1, c])
        });
        let (h, n) = match (cond, codes) {
            (Some(s), Some(x)) => {
                let mut map = Vec::with_capacity(batch * (k + 1) * c);
                for bi in 0..batch {
                    map.extend((0..c).map(|j| gather_index(0, bi * c + j)));
                    map.extend((0..k * c).map(|j| gather_index(1, bi * k * c + j)));
                }
                (b.gather(&[&s, &x], &map, &[batch, k + 1, c]), k + 1)
            }
            (Some(s), None) => (s, 1),
            (None, Some(x)) => (x, k),
            (None, None) => unreachable!("a pass records at least one row"),
        };
        let pe = b.select(&self.pos_embed, strides(pos0 * c, c, 0), 1, n, c);
        let mut h = b.axpby(&h, &pe, 1.0, 1.0);
        for (blk, src) in self.blocks.iter().zip(kv) {
            h = blk.forward(b, &h, pos0, src);
        }
        if !all_rows && n > 1 {
            h = b.select(&h, strides((n - 1) * c, c, n * c), batch, 1, c);
        }
        let h = self.ln_f.forward(b, &h);
        self.head.forward(b, &h, LinearOpts::default(), None)
    }
}

/// The codes a pass embeds: ids from the host, or a `[batch * k]` id tensor already on the device.
enum Codes<'a, B: Backend> {
    Host(&'a [u32]),
    Device(&'a B::T),
}

impl<B: Backend> Clone for Codes<'_, B> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<B: Backend> Copy for Codes<'_, B> {}

/// Incremental decoding state of a batch: word K/V per cross block and K/V caches per GPT
/// block, all persistent backend states. Reusable: [`Decoder::prefill`] starts over.
pub struct Decoder<B: Backend> {
    batch: usize,
    words: usize,
    word_kv: Vec<B::T>,
    kv: Vec<B::T>,
    len: usize,
}

impl<B: Backend> Decoder<B> {
    /// Sequences in the batch.
    pub fn batch(&self) -> usize {
        self.batch
    }
    /// Sequence rows cached so far (the sentence token counts).
    pub fn len(&self) -> usize {
        self.len
    }
    /// True before the first prefill.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Records the start of a generation: the words' K/V, then the sentence token and the
    /// `prefix` codes (`batch * k`, batch-major). Returns the logits `[batch, 1 + k, classes]`
    /// when `all_rows`, else `[batch, 1, classes]` of the last row. Nothing runs until the
    /// caller reads.
    pub fn prefill(&mut self, b: &mut B, t: &Transformer<B>, cond: &Conditioning<B>, prefix: &[u32], all_rows: bool) -> Result<B::T> {
        let clip = t.config.clip_dim;
        let c = t.config.embed_dim;
        if b.shape(cond.word) != [self.batch, self.words, clip] || b.shape(cond.sentence) != [self.batch, clip] {
            return Err(Error::invalid(format!(
                "decoder for batch {} x {} words: got word features {:?}, sentence features {:?}",
                self.batch, self.words, b.shape(cond.word), b.shape(cond.sentence)
            )));
        }
        if !prefix.len().is_multiple_of(self.batch) {
            return Err(Error::invalid(format!("{} prefix ids do not split over a batch of {}", prefix.len(), self.batch)));
        }
        let k = prefix.len() / self.batch;
        t.check_ids(prefix, k + 1)?;
        let wp = t.word_emb.forward(b, cond.word, LinearOpts::default(), None);
        for (blk, state) in t.cross.iter().zip(&self.word_kv) {
            let kv = blk.word_kv(b, &wp);
            let bs = self.words * 2 * c;
            b.copy_into(&kv, strides(0, 2 * c, bs), state, strides(0, 2 * c, bs), self.batch, self.words, 2 * c);
        }
        let kv = self.sources(t);
        let logits = t.record(b, &self.word_kv, self.words, Some(cond.sentence), Codes::Host(prefix), self.batch, 0, &kv, all_rows);
        self.len = k + 1;
        Ok(logits)
    }

    /// Records one code per sequence at the next position; returns `[batch, 1, classes]`.
    pub fn step(&mut self, b: &mut B, t: &Transformer<B>, ids: &[u32]) -> Result<B::T> {
        self.require_prefill()?;
        if ids.len() != self.batch {
            return Err(Error::invalid(format!("step needs {} ids (one per sequence), got {}", self.batch, ids.len())));
        }
        t.check_ids(ids, self.len + 1)?;
        self.record_step(b, t, Codes::Host(ids))
    }

    /// [`Decoder::step`] with the codes already on the device: `ids` is a `[batch]` id state
    /// written by [`Backend::sample_into`] in an earlier pass, so this step can be submitted
    /// before that pass's ids are read back.
    pub fn step_on_device(&mut self, b: &mut B, t: &Transformer<B>, ids: &B::T) -> Result<B::T> {
        self.require_prefill()?;
        if b.shape(ids) != [self.batch] {
            return Err(Error::invalid(format!("step needs a [{}] id tensor, got {:?}", self.batch, b.shape(ids))));
        }
        // The sampler draws from `classes` ids, all rows of tok_emb.
        if t.config.classes() > t.tok_rows {
            return Err(Error::invalid(format!("{} classes exceed tok_emb's {} rows", t.config.classes(), t.tok_rows)));
        }
        t.check_ids(&[], self.len + 1)?;
        self.record_step(b, t, Codes::Device(ids))
    }

    fn require_prefill(&self) -> Result<()> {
        if self.len == 0 {
            return Err(Error::invalid("decoder step before prefill"));
        }
        Ok(())
    }

    /// Records one code per sequence at the next position (the ids already checked).
    fn record_step(&mut self, b: &mut B, t: &Transformer<B>, codes: Codes<B>) -> Result<B::T> {
        let kv = self.sources(t);
        let logits = t.record(b, &self.word_kv, self.words, None, codes, self.batch, self.len, &kv, false);
        self.len += 1;
        Ok(logits)
    }

    fn sources<'a>(&'a self, t: &Transformer<B>) -> Vec<KvSource<'a, B>> {
        self.kv.iter().map(|kv| KvSource::Cache { kv, block_size: t.config.block_size }).collect()
    }
}
