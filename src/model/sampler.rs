//! Autoregressive code generation (spec §4.1) on the backend: per step one recorded pass
//! (the new row of every sequence through the cached decoder, logits, `sample`) and one small
//! readback of the sampled ids, which feed the next step's `tok_emb` lookup. Where the backend
//! pipelines decoding (GPUs), the ids also stay on the device and the next step is submitted
//! before they are read back, so the device does not idle during the host's round trip.

use crate::backend::Backend;
use crate::model::transformer::{Conditioning, Transformer};
use crate::ops::{RowDraw, SampleSpec};
use crate::{Error, Result, Tensor};
use std::time::{Duration, Instant};

/// How codes are drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleOptions {
    /// Argmax (the official `if_categorial=False`) instead of a multinomial draw.
    pub greedy: bool,
    /// Seed of the draws; sequence r of a batch draws from its own stream of `(seed, r)`.
    pub seed: u64,
    /// Softmax temperature (1 = the official sampler).
    pub temperature: f32,
    /// Keep only the k most likely classes (0 = all, the official sampler).
    pub top_k: usize,
    /// END is masked until a sequence has this many codes. The official code crashes when END
    /// comes first (spec §4.1 step 5), hence the default 1.
    pub min_tokens: usize,
    /// Cap on the codes per sequence (at most `block_size - 1`, the official cap of 50).
    pub max_tokens: Option<usize>,
}

impl Default for SampleOptions {
    fn default() -> Self {
        SampleOptions { greedy: false, seed: 0, temperature: 1.0, top_k: 0, min_tokens: 1, max_tokens: None }
    }
}

/// Stacks `(word [words, clip] or [1, words, clip], sentence [clip] or [1, clip])` pairs into
/// `[batch, words, clip]` and `[batch, clip]`, checking shapes and values.
pub fn stack_conditions<B: Backend>(t: &Transformer<B>, conds: &[(Tensor, Tensor)]) -> Result<(Tensor, Tensor)> {
    let clip = t.config.clip_dim;
    let mut words = None;
    let (mut w, mut s) = (Vec::new(), Vec::new());
    for (i, (word, sentence)) in conds.iter().enumerate() {
        let (batch, n) = t.check_features(word, sentence).map_err(|e| Error::invalid(format!("condition {i}: {e}")))?;
        if batch != 1 {
            return Err(Error::invalid(format!("condition {i}: one text per condition, got a batch of {batch}")));
        }
        if *words.get_or_insert(n) != n {
            return Err(Error::invalid(format!("condition {i}: {n} word positions, condition 0 has {}", words.unwrap())));
        }
        w.extend_from_slice(&word.data);
        s.extend_from_slice(&sentence.data);
    }
    let words = words.unwrap_or(0);
    Ok((Tensor::new(vec![conds.len(), words, clip], w)?, Tensor::new(vec![conds.len(), clip], s)?))
}

/// Generates one code sequence per condition, all in one batch (END excluded). Each sequence
/// stops at END or at the cap; finished sequences keep riding along in the batch with their
/// output frozen, so a sequence gets the same greedy codes alone or in any batch.
pub fn generate<B: Backend>(b: &mut B, t: &Transformer<B>, conds: &[(Tensor, Tensor)], opts: &SampleOptions) -> Result<Vec<Vec<u32>>> {
    generate_timed(b, t, conds, opts, 0, &mut Vec::new())
}

/// [`generate`], recording when each step's ids reached the host (from the call's start, so the
/// first entry includes the prefill): the cost of a step at each sequence length. Sequence r
/// draws from stream `first_row + r` of `opts.seed`.
pub fn generate_timed<B: Backend>(b: &mut B, t: &Transformer<B>, conds: &[(Tensor, Tensor)], opts: &SampleOptions, first_row: u32, step_done: &mut Vec<Duration>) -> Result<Vec<Vec<u32>>> {
    let seqs: Vec<SequenceDraw> = (0..conds.len() as u32).map(|r| SequenceDraw { options: opts.clone(), stream: first_row.wrapping_add(r) }).collect();
    generate_sequences(b, t, conds, &seqs, step_done, &mut |_, _| true)
}

/// One sequence's sampling options and its stream of draws under their seed.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceDraw {
    /// How its codes are drawn, and how many.
    pub options: SampleOptions,
    /// Its stream: its draws depend on (seed, stream, step) only, never on its batch row.
    pub stream: u32,
}

/// The most codes `opts` allows under the model's `cap`, or the option at fault. Errors, not
/// silent clamps: the caller asked for something the model cannot give.
pub fn max_codes(opts: &SampleOptions, cap: usize) -> Result<usize> {
    // The kernels scale logits by 1/T: a T whose reciprocal overflows (1e-39) is refused too.
    let temperature_ok = opts.temperature > 0.0 && opts.temperature.is_finite() && (1.0 / opts.temperature).is_finite();
    if opts.greedy && (opts.temperature != 1.0 || opts.top_k != 0) {
        return Err(Error::option("greedy", format!("greedy decoding takes the most likely code, so temperature {} and top-k {} would be ignored: leave them at 1 and 0, or sample instead", opts.temperature, opts.top_k)));
    }
    if !opts.greedy && !temperature_ok {
        return Err(Error::option("temperature", format!("temperature must be positive, finite and at least {:e} (1/T must be finite), got {}", 1.0 / f32::MAX, opts.temperature)));
    }
    let max = match opts.max_tokens {
        Some(0) => return Err(Error::option("max_tokens", "max tokens must be at least 1")),
        Some(m) if m > cap => {
            return Err(Error::option("max_tokens", format!("max tokens {m} exceeds the model's {cap} codes per sequence (block_size - 1)")))
        }
        Some(m) => m,
        None => cap,
    };
    if opts.min_tokens > max {
        return Err(Error::option("min_tokens", format!("min tokens {} exceeds the {max} codes a sequence may have (max tokens, or the model's cap)", opts.min_tokens)));
    }
    Ok(max)
}

/// Generates one code sequence per condition in one batch, each with its own options
/// (greedy or drawn, seed and stream, temperature, top-k, length bounds), calling
/// `on_step(step, codes so far)` after every step; its `false` stops the generation with
/// [`Error::Cancelled`], after the step in flight has been read back, so the backend is ready
/// for the next request.
pub fn generate_sequences<B: Backend>(
    b: &mut B,
    t: &Transformer<B>,
    conds: &[(Tensor, Tensor)],
    seqs: &[SequenceDraw],
    step_done: &mut Vec<Duration>,
    on_step: &mut dyn FnMut(usize, &[Vec<u32>]) -> bool,
) -> Result<Vec<Vec<u32>>> {
    generate_window_ending(b, t, conds, seqs, &Window::default(), step_done, on_step, &|_| false)
}

/// Where in a longer motion a call to [`generate_window`] samples: after `prefix` (the same
/// number of codes for every sequence, batch-major), with draw `first_step` for its first code.
/// Lengths (`min_tokens`, `max_tokens`) count the codes this call adds.
#[derive(Clone, Copy, Debug, Default)]
pub struct Window<'a> {
    /// Codes already in the window, `batch * k` ids; each sequence's first `k` positions.
    pub prefix: &'a [u32],
    /// Index of the first draw in each sequence's stream: a motion sampled over several windows
    /// never draws the same random number twice.
    pub first_step: u32,
}

/// [`generate_sequences`] after a prefix of codes: the window holds `block_size - 1` codes,
/// so at most `block_size - 1 - k` new ones per sequence (`max_tokens` may not ask for more).
pub fn generate_window<B: Backend>(
    b: &mut B,
    t: &Transformer<B>,
    conds: &[(Tensor, Tensor)],
    seqs: &[SequenceDraw],
    window: &Window,
    step_done: &mut Vec<Duration>,
    on_step: &mut dyn FnMut(usize, &[Vec<u32>]) -> bool,
) -> Result<Vec<Vec<u32>>> {
    generate_window_ending(b, t, conds, seqs, window, step_done, on_step, &|_| false)
}

/// [`generate_window`] where `ended(row)`, asked before each step of every live row, ends that
/// row where it is (its requester has gone): it keeps the codes it has and no longer holds the
/// batch open, which ends when every row has finished or ended.
#[allow(clippy::too_many_arguments)]
pub fn generate_window_ending<B: Backend>(
    b: &mut B,
    t: &Transformer<B>,
    conds: &[(Tensor, Tensor)],
    seqs: &[SequenceDraw],
    window: &Window,
    step_done: &mut Vec<Duration>,
    on_step: &mut dyn FnMut(usize, &[Vec<u32>]) -> bool,
    ended: &dyn Fn(usize) -> bool,
) -> Result<Vec<Vec<u32>>> {
    let start = Instant::now();
    step_done.clear();
    let cfg = t.config;
    if conds.is_empty() {
        return Ok(Vec::new());
    }
    if seqs.len() != conds.len() {
        return Err(Error::invalid(format!("{} conditions but {} sequence options", conds.len(), seqs.len())));
    }
    let prefix = window.prefix;
    if !prefix.len().is_multiple_of(conds.len()) {
        return Err(Error::invalid(format!("{} prefix codes do not split over {} sequences", prefix.len(), conds.len())));
    }
    let k = prefix.len() / conds.len();
    let cap = cfg.block_size - 1;
    if k >= cap {
        return Err(Error::invalid(format!("a prefix of {k} codes leaves no room in the model's window of {cap}")));
    }
    let room = cap - k;
    if let Some(m) = seqs.iter().filter_map(|s| s.options.max_tokens).find(|&m| k > 0 && m > room) {
        return Err(Error::option("max_tokens", format!("max tokens {m} exceeds the {room} codes left in the window after a prefix of {k}")));
    }
    let maxes: Vec<usize> = seqs.iter().map(|s| max_codes(&s.options, room)).collect::<Result<_>>()?;
    let max = maxes.iter().copied().max().unwrap_or(room);
    let (word, sentence) = stack_conditions(t, conds)?;
    let (batch, words) = (word.shape[0], word.shape[1]);
    let mut dec = t.decoder(b, batch, words)?;
    let (wt, st) = (b.input(&word), b.input(&sentence));
    let mut logits = dec.prefill(b, t, &Conditioning { word: &wt, sentence: &st }, prefix, false)?;
    let end = cfg.end_id();
    let first = window.first_step;
    if first.checked_add(room as u32).is_none() {
        return Err(Error::invalid(format!("draw index {first} is too late in the stream for {room} more codes")));
    }
    // Every live sequence has `step` new codes at step `first + step`: END is masked while
    // below its minimum.
    let draws: Vec<RowDraw> = seqs
        .iter()
        .map(|s| {
            let o = &s.options;
            let min_tokens = (first as usize).saturating_add(o.min_tokens).min(u32::MAX as usize) as u32;
            RowDraw { greedy: o.greedy, seed: o.seed, stream: s.stream, temperature: o.temperature, top_k: o.top_k, min_tokens }
        })
        .collect();
    let spec_at = |step: u32| SampleSpec { step: first + step, mask_id: Some(end), rows: draws.clone() };
    let mut codes = Codes { out: vec![Vec::new(); batch], done: vec![false; batch], end, max: maxes };
    if b.pipelines_decode() {
        // Step s + 1 embeds step s's ids from the device state and is in flight while the host
        // reads step s's ids; at most one step (after the last END) is wasted.
        let ids_state = b.state("sampled ids", &[batch])?;
        b.sample_into(&logits, batch, cfg.classes(), 0, cfg.classes(), &spec_at(0), &ids_state);
        let mut pending = b.begin_read_ids(&ids_state)?;
        for step in 0u32.. {
            let next = if (step as usize) + 1 < max {
                let logits = dec.step_on_device(b, t, &ids_state)?;
                b.sample_into(&logits, batch, cfg.classes(), 0, cfg.classes(), &spec_at(step + 1), &ids_state);
                Some(b.begin_read_ids(&ids_state)?)
            } else {
                None
            };
            let ids = b.finish_read_ids(pending)?;
            step_done.push(start.elapsed());
            codes.end_rows(ended);
            let finished = codes.take(&ids, first + step)?;
            let go_on = on_step(step as usize, &codes.out);
            if finished || !go_on {
                if let Some(n) = next {
                    b.finish_read_ids(n)?;
                }
                if !go_on && !finished {
                    return Err(Error::Cancelled);
                }
                break;
            }
            pending = next.expect("below the cap a live sequence has a next step");
        }
        return Ok(codes.out);
    }
    for step in 0u32.. {
        let ids = b.sample(&logits, batch, cfg.classes(), 0, cfg.classes(), &spec_at(step));
        let ids = b.read_ids(&ids)?;
        step_done.push(start.elapsed());
        codes.end_rows(ended);
        let finished = codes.take(&ids, first + step)?;
        if !on_step(step as usize, &codes.out) && !finished {
            return Err(Error::Cancelled);
        }
        if finished {
            break;
        }
        logits = dec.step(b, t, &ids)?;
    }
    Ok(codes.out)
}

/// The codes of a batch so far; finished sequences keep their output frozen.
struct Codes {
    out: Vec<Vec<u32>>,
    done: Vec<bool>,
    end: u32,
    /// Each sequence's cap.
    max: Vec<usize>,
}

impl Codes {
    /// Ends the live rows `ended` names.
    fn end_rows(&mut self, ended: &dyn Fn(usize) -> bool) {
        for (r, done) in self.done.iter_mut().enumerate() {
            if !*done && ended(r) {
                *done = true;
            }
        }
    }

    /// Takes one sampled id per sequence (drawn at `step` of the stream); true when every
    /// sequence is done. A live row whose logits were not finite is an error naming the step.
    fn take(&mut self, ids: &[u32], step: u32) -> Result<bool> {
        for (r, &id) in ids.iter().enumerate() {
            if self.done[r] {
                continue;
            }
            if id == crate::ops::NON_FINITE_ID {
                return Err(Error::invalid(format!(
                    "sampling step {step}, batch row {r}: the logits hold NaN or +inf (code {} of the sequence); the weights or the text features produce values the model cannot compute with",
                    self.out[r].len()
                )));
            }
            if id == self.end {
                self.done[r] = true;
            } else {
                self.out[r].push(id);
                self.done[r] = self.out[r].len() >= self.max[r];
            }
        }
        Ok(self.done.iter().all(|&d| d))
    }
}
