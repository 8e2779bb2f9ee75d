//! How many request rows (prompt × sample) one batch runs: as many as the device's free memory
//! and its largest binding allow, estimated from the loaded model's sizes before anything is
//! allocated, so a request of any size runs in chunks instead of failing (or meeting the OOM
//! killer on CPU devices).

use super::{Engine, GenerateOptions};
use crate::backend::Backend;
use crate::{Error, Result};
use std::ops::Range;

/// Most rows a batch gets by default: beyond this a batch reads the weights no less often per
/// row, and a request's first motions wait longer.
pub const DEFAULT_MAX_ROWS: usize = 64;

/// Share of the device's free memory one batch may plan for (the rest is headroom for the pass
/// plan's intermediates, the driver and the host).
const MEMORY_SHARE: u64 = 4;

impl<B: Backend> Engine<B> {
    /// Device bytes one row of a batch may hold at once, on the high side: its KV caches and
    /// words' keys/values, one decode step's activations and logits, its prompt's CLIP
    /// activations and its VQ decode, in f32, doubled for the plan's overlaps.
    pub fn bytes_per_row(&self) -> u64 {
        let (t, c, v) = (&self.model.transformer.config, &self.model.clip.config, self.model.vqvae.config());
        let (words, frames) = self.words_and_frames();
        let layers = t.num_layers_base + t.num_layers_head;
        let floats = 2 * layers * t.block_size * t.embed_dim
            + 2 * t.num_layers_cross * words * t.embed_dim
            + t.embed_dim * (2 * t.fc_rate + 8)
            + 2 * t.classes()
            + c.context * (c.mlp_width + 6 * c.width)
            + frames * (6 * v.width + 2 * v.channels);
        2 * 4 * floats as u64
    }

    /// The largest single buffer per row (one layer's KV cache or words' K/V, a CLIP MLP
    /// activation, a decoder activation): rows × this must fit one binding.
    fn largest_binding_per_row(&self) -> u64 {
        let (t, c, v) = (&self.model.transformer.config, &self.model.clip.config, self.model.vqvae.config());
        let (words, frames) = self.words_and_frames();
        let floats = [2 * t.block_size * t.embed_dim, 2 * words * t.embed_dim, c.context * c.mlp_width, frames * v.width, t.classes()];
        4 * floats.into_iter().max().unwrap_or(1) as u64
    }

    /// Word positions a row conditions on, and the frames of its longest motion.
    pub(crate) fn words_and_frames(&self) -> (usize, usize) {
        let (t, c, v) = (&self.model.transformer.config, &self.model.clip.config, self.model.vqvae.config());
        (t.word_positions.unwrap_or(c.context), (t.block_size - 1) * v.frames_per_code())
    }

    /// Rows per batch for a request of `rows` rows: `opts.batch_size` where given, else what the
    /// device's free memory and largest binding allow, at most [`DEFAULT_MAX_ROWS`].
    pub fn rows_per_batch(&self, rows: usize, opts: &GenerateOptions) -> Result<usize> {
        if let Some(n) = opts.batch_size {
            if n == 0 {
                return Err(Error::option("batch_size", "batch size must be at least 1"));
            }
            return Ok(n.min(rows).max(1));
        }
        let bounds = self.backend.memory_bounds();
        let mut n = DEFAULT_MAX_ROWS as u64;
        if let Some(free) = bounds.available {
            n = n.min(free / MEMORY_SHARE / self.bytes_per_row().max(1));
        }
        if let Some(max) = bounds.max_binding {
            n = n.min(max / self.largest_binding_per_row().max(1));
        }
        Ok((n as usize).clamp(1, rows.max(1)))
    }

    /// The request's rows (`texts` × `opts.samples`, prompt-major) in batches of
    /// [`Engine::rows_per_batch`], each a range of row indices for [`Engine::generate_rows`].
    pub fn batches(&self, texts: usize, opts: &GenerateOptions) -> Result<Vec<Range<usize>>> {
        if texts == 0 {
            return Err(Error::invalid("no prompts given"));
        }
        if opts.samples == 0 {
            return Err(Error::option("samples", "samples must be at least 1"));
        }
        let rows = texts.checked_mul(opts.samples).filter(|&r| r <= u32::MAX as usize).ok_or_else(|| {
            Error::option("samples", format!("{texts} prompts × {} samples is more motions than one request can hold", opts.samples))
        })?;
        let per = self.rows_per_batch(rows, opts)?;
        Ok((0..rows).step_by(per).map(|r| r..(r + per).min(rows)).collect())
    }
}
