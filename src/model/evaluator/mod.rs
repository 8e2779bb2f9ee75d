//! The T2M text-motion matching evaluator (Guo et al., CVPR 2022) that AttT2M's evaluation
//! scores with (spec §7): the three encoders ([`encoders`]) over the bi-GRU ([`gru`]) and the
//! official wrapper's `get_co_embeddings` ([`Evaluator::co_embeddings`]).
//!
//! Weights: `text_mot_match/model/finest.tar` read by [`crate::io::evaluator`] into one store
//! under `movement_encoder.`, `text_encoder.` and `motion_encoder.`; every size comes from its
//! shapes.

pub mod encoders;
pub mod gru;

use crate::backend::Backend;
use crate::io::weights::WeightStore;
use crate::{Error, Result, Tensor};
use encoders::{MotionEncoder, MovementEncoder, TextEncoder};

/// Frames per movement step (`opt.unit_length` of the official `Comp_v6_KLD005/opt.txt`; the
/// movement encoder's two stride-2 convolutions): motion lengths are divided by it.
pub const UNIT_LENGTH: usize = 4;

/// Channels of the motion the movement encoder does not see (the foot contacts, `[..., :-4]`).
pub const CONTACT_CHANNELS: usize = 4;

/// Sizes of a loaded evaluator (all read from the checkpoint's shapes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct EvaluatorConfig {
    /// Motion feature channels (movement encoder input + 4): 263 HumanML3D, 251 KIT.
    pub channels: usize,
    /// Movement feature size.
    pub movement: usize,
    /// Word vector size (300).
    pub word: usize,
    /// Part-of-speech classes (15).
    pub pos: usize,
    /// Embedding size (512 released).
    pub embedding: usize,
}

/// The three encoders on one backend.
pub struct Evaluator<B: Backend> {
    /// Sizes.
    pub config: EvaluatorConfig,
    movement: MovementEncoder<B>,
    text: TextEncoder<B>,
    motion: MotionEncoder<B>,
}

/// The arguments of `get_co_embeddings`, as host tensors.
#[derive(Clone, Debug)]
pub struct CoInputs<'a> {
    /// `[batch, words, word]` GloVe vectors.
    pub word_embs: &'a Tensor,
    /// `[batch, words, pos]` part-of-speech one-hots.
    pub pos_ohot: &'a Tensor,
    /// Caption lengths (sos and eos included), descending as `pack_padded_sequence` demands.
    pub cap_lens: &'a [usize],
    /// `[batch, frames, channels]` normalized motions, zero past their lengths.
    pub motions: &'a Tensor,
    /// Motion lengths in frames.
    pub m_lens: &'a [usize],
}

impl<B: Backend> Evaluator<B> {
    /// Loads the encoders from a store holding `movement_encoder.*`, `text_encoder.*` and
    /// `motion_encoder.*`, checking that their sizes fit together.
    pub fn load(b: &mut B, s: &WeightStore) -> Result<Self> {
        let movement = MovementEncoder::load(b, s, "movement_encoder.")?;
        let text = TextEncoder::load(b, s, "text_encoder.")?;
        let motion = MotionEncoder::load(b, s, "motion_encoder.")?;
        let bad = |m: String| Err(Error::format(&s.path, m));
        if motion.input != movement.output {
            return bad(format!("the motion encoder takes {}-d movements but the movement encoder gives {}", motion.input, movement.output));
        }
        if motion.output() != text.output() {
            return bad(format!("the text encoder embeds in {} dimensions, the motion encoder in {}", text.output(), motion.output()));
        }
        let config = EvaluatorConfig { channels: movement.input + CONTACT_CHANNELS, movement: movement.output, word: text.word, pos: text.pos, embedding: text.output() };
        Ok(Evaluator { config, movement, text, motion })
    }

    /// Records the text encoder: `word_embs` `[batch, l, word]`, `pos_ohot` `[batch, l, pos]`.
    pub fn record_text(&self, b: &mut B, word_embs: &Tensor, pos_ohot: &Tensor, cap_lens: &[usize]) -> Result<B::T> {
        let c = &self.config;
        let batch = cap_lens.len();
        let words = word_embs.shape.get(1).copied().unwrap_or(0);
        if word_embs.shape != [batch, words, c.word] || pos_ohot.shape != [batch, words, c.pos] {
            return Err(Error::invalid(format!(
                "text inputs: expected word_embs [{batch}, L, {}] and pos_ohot [{batch}, L, {}] for {batch} caption lengths, got {:?} and {:?}",
                c.word, c.pos, word_embs.shape, pos_ohot.shape
            )));
        }
        if let Some(i) = (1..batch).find(|&i| cap_lens[i] > cap_lens[i - 1]) {
            return Err(Error::invalid(format!(
                "cap_lens must be in descending order (pack_padded_sequence with enforce_sorted, as the official text encoder runs it): {} at {i} follows {}",
                cap_lens[i],
                cap_lens[i - 1]
            )));
        }
        let w = b.input(word_embs);
        let p = b.input(pos_ohot);
        self.text.forward(b, &w, &p, cap_lens)
    }

    /// Records the movement and motion encoders on `motions` `[batch, frames, channels]` with
    /// `m_lens` frames each: (movements `[batch, frames / 4, movement]`, embeddings
    /// `[batch, embedding]`). The motion encoder runs `m_len / 4` steps per motion.
    pub fn record_motion(&self, b: &mut B, motions: &Tensor, m_lens: &[usize]) -> Result<(B::T, B::T)> {
        let c = &self.config;
        let batch = m_lens.len();
        let frames = motions.shape.get(1).copied().unwrap_or(0);
        if motions.shape != [batch, frames, c.channels] {
            return Err(Error::invalid(format!("motions: expected [{batch}, frames, {}] for {batch} lengths, got {:?}", c.channels, motions.shape)));
        }
        let steps = self.movement.steps(frames);
        let lens: Vec<usize> = m_lens.iter().map(|&m| m / UNIT_LENGTH).collect();
        if let Some(i) = (0..batch).find(|&i| lens[i] == 0 || lens[i] > steps) {
            return Err(Error::invalid(format!(
                "motion {i}: length {} frames gives {} movement steps, outside 1..={steps} ({frames} frames given, {UNIT_LENGTH} per step)",
                m_lens[i], lens[i]
            )));
        }
        // motions[..., :-4]: the movement encoder never sees the foot contacts.
        let keep = c.channels - CONTACT_CHANNELS;
        let data: Vec<f32> = motions.data.chunks_exact(c.channels).flat_map(|row| row[..keep].iter().copied()).collect();
        let x = b.input(&Tensor::new(vec![batch, frames, keep], data)?);
        let movements = self.movement.forward(b, &x);
        let emb = self.motion.forward(b, &movements, &lens)?;
        Ok((movements, emb))
    }

    /// The official `EvaluatorModelWrapper.get_co_embeddings` (AttT2M's version: outputs in
    /// input order): (text embeddings, motion embeddings), `[batch, embedding]` each, in one pass.
    pub fn co_embeddings(&self, b: &mut B, x: &CoInputs) -> Result<(Tensor, Tensor)> {
        if x.cap_lens.len() != x.m_lens.len() {
            return Err(Error::invalid(format!("{} caption lengths but {} motion lengths", x.cap_lens.len(), x.m_lens.len())));
        }
        let text = self.record_text(b, x.word_embs, x.pos_ohot, x.cap_lens)?;
        let (_, motion) = self.record_motion(b, x.motions, x.m_lens)?;
        let mut got = b.read(&[&text, &motion])?;
        let motion = got.pop().expect("two outputs");
        Ok((got.pop().expect("two outputs"), motion))
    }

    /// The movement features of `motions` (the movement encoder alone).
    pub fn movements(&self, b: &mut B, motions: &Tensor, m_lens: &[usize]) -> Result<Tensor> {
        let (mv, _) = self.record_motion(b, motions, m_lens)?;
        Ok(b.read(&[&mv])?.remove(0))
    }
}
