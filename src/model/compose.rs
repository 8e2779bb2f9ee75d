//! Long motions from the autoregressive sampler: a script of segments, each under its own
//! text, sampled one after another into one code sequence, conditioned on the codes before it.
//! The model's window holds `block_size - 1` codes (50, 10 s of HumanML3D); when it is full the
//! window slides: the last `keep` codes become the prefix of a fresh window (the KV caches are
//! re-prefilled) and sampling goes on. A segment's text switch is a slide too, so every window
//! starts from at most `keep` codes of context.

use crate::backend::Backend;
use crate::model::sampler::{generate_window, SampleOptions, SequenceDraw, Window};
use crate::model::transformer::Transformer;
use crate::{Error, Result, Tensor};
use std::ops::Range;

/// Codes kept as context when the window slides or the text changes: about half the window, so
/// each window adds as many codes as it keeps (24 of 50: 4.8 s kept, 5.2 s added on HumanML3D).
pub const DEFAULT_KEEP: usize = 24;

/// One segment to sample: its text's conditioning and how many codes it gets.
#[derive(Clone, Copy, Debug)]
pub struct SegmentPlan<'a> {
    /// Word features `[words, clip]` and sentence feature `[clip]` of its text.
    pub cond: &'a (Tensor, Tensor),
    /// Exactly this many codes (END masked before, the segment cut at it); None: END decides,
    /// within the sampling options' `min_tokens` and `max_tokens` (at most a window's worth).
    pub codes: Option<usize>,
}

/// One window of a composition: the codes it saw as context and the codes it added.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WindowSpan {
    /// The segment it sampled.
    pub segment: usize,
    /// Indices (into the whole sequence) of its prefix codes.
    pub context: Range<usize>,
    /// Indices of the codes it sampled (`context.end..`).
    pub new: Range<usize>,
}

/// A composed code sequence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ComposedCodes {
    /// The whole sequence: the given prefix, then every segment's codes.
    pub codes: Vec<u32>,
    /// Codes of the given prefix (`codes[..prefix]`).
    pub prefix: usize,
    /// Each segment's codes, as indices into `codes`.
    pub segments: Vec<Range<usize>>,
    /// Every window sampled, in order.
    pub windows: Vec<WindowSpan>,
}

/// Checks `keep` against the model's window; the error names the option.
pub fn check_keep(keep: usize, cap: usize) -> Result<()> {
    if keep >= cap {
        return Err(Error::option("keep", format!("keep (--keep) {keep} leaves no room: the window holds {cap} codes, so keep at most {}", cap - 1)));
    }
    Ok(())
}

/// Samples `segments` after `prefix` into one sequence, drawing from stream `draw.stream` of
/// `draw.options.seed` (its `min_tokens`/`max_tokens` bound free-length segments only).
/// `on_code(segment, codes so far)` runs after every sampled code; `false` cancels.
pub fn compose<B: Backend>(
    b: &mut B,
    t: &Transformer<B>,
    prefix: &[u32],
    segments: &[SegmentPlan],
    draw: &SequenceDraw,
    keep: usize,
    on_code: &mut dyn FnMut(usize, &[u32]) -> bool,
) -> Result<ComposedCodes> {
    let cap = t.config.block_size - 1;
    check_keep(keep, cap)?;
    if segments.is_empty() {
        return Err(Error::invalid("a composition needs at least one segment"));
    }
    let free_max = crate::model::sampler::max_codes(&draw.options, cap)?;
    for (i, s) in segments.iter().enumerate() {
        if s.codes == Some(0) {
            return Err(Error::option("length", format!("segment {i} asks for no codes (a segment needs at least one)")));
        }
    }
    let num_vq = t.config.num_vq;
    if let Some((i, &c)) = prefix.iter().enumerate().find(|(_, &c)| c as usize >= num_vq) {
        return Err(Error::invalid(format!("prefix code {c} at position {i} is out of range: the codebook has {num_vq} codes")));
    }
    let mut codes = prefix.to_vec();
    let mut spans = Vec::with_capacity(segments.len());
    let mut windows = Vec::new();
    // Draws consumed so far: each window continues the stream where the last one stopped.
    let mut drawn: u32 = 0;
    for (si, seg) in segments.iter().enumerate() {
        let start = codes.len();
        // Fixed: exactly n codes. Free: END decides after `min_tokens`, at most `free_max`.
        let (target, min_free) = match seg.codes {
            Some(n) => (n, n),
            None => (free_max, draw.options.min_tokens.max(1)),
        };
        loop {
            let produced = codes.len() - start;
            let context = codes.len() - keep.min(codes.len())..codes.len();
            let room = cap - context.len();
            let this = room.min(target - produced);
            let min_tokens = min_free.saturating_sub(produced).min(this);
            let options = SampleOptions { min_tokens, max_tokens: Some(this), ..draw.options.clone() };
            let seq = SequenceDraw { options, stream: draw.stream };
            let win = Window { prefix: &codes[context.clone()], first_step: drawn };
            let base = codes.clone();
            let mut step_done = Vec::new();
            let mut on_step = |_: usize, rows: &[Vec<u32>]| {
                let mut all = base.clone();
                all.extend_from_slice(&rows[0]);
                on_code(si, &all)
            };
            let got = generate_window(b, t, std::slice::from_ref(seg.cond), std::slice::from_ref(&seq), &win, &mut step_done, &mut on_step)?.remove(0);
            let ended = got.len() < this;
            drawn = drawn.saturating_add(got.len() as u32 + ended as u32);
            let new = codes.len()..codes.len() + got.len();
            codes.extend_from_slice(&got);
            windows.push(WindowSpan { segment: si, context, new });
            if ended || codes.len() - start >= target {
                break;
            }
        }
        spans.push(start..codes.len());
    }
    Ok(ComposedCodes { codes, prefix: prefix.len(), segments: spans, windows })
}
