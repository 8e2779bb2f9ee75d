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
        return Err(Error::option("keep", format!("keep {keep} leaves no room: the window holds {cap} codes, so keep at most {}", cap - 1)));
    }
    Ok(())
}

/// Samples `segments` after `prefix` into one sequence per draw: sequence r draws from stream
/// `draws[r].stream` of its seed (its `min_tokens`/`max_tokens` bound free-length segments
/// only). Where every segment has a fixed length the sequences' windows line up and run as one
/// batch; otherwise one after another. A sequence is the same either way.
/// `on_code(segment, codes so far of each sequence in flight)` runs after every sampled code;
/// `false` cancels.
pub fn compose<B: Backend>(
    b: &mut B,
    t: &Transformer<B>,
    prefix: &[u32],
    segments: &[SegmentPlan],
    draws: &[SequenceDraw],
    keep: usize,
    on_code: &mut dyn FnMut(usize, &[Vec<u32>]) -> bool,
) -> Result<Vec<ComposedCodes>> {
    let cap = t.config.block_size - 1;
    check_keep(keep, cap)?;
    if segments.is_empty() {
        return Err(Error::invalid("a composition needs at least one segment"));
    }
    for d in draws {
        crate::model::sampler::max_codes(&d.options, cap)?;
    }
    for (i, s) in segments.iter().enumerate() {
        if s.codes == Some(0) {
            return Err(Error::option("length", format!("segment {i} asks for no codes (a segment needs at least one)")));
        }
    }
    let num_vq = t.config.num_vq;
    if let Some((i, &c)) = prefix.iter().enumerate().find(|(_, &c)| c as usize >= num_vq) {
        return Err(Error::invalid(format!("prefix code {c} at position {i} is out of range: the codebook has {num_vq} codes")));
    }
    if draws.len() > 1 && segments.iter().any(|s| s.codes.is_none()) {
        // END makes free segments end apart: each sequence alone.
        let mut out = Vec::with_capacity(draws.len());
        for d in draws {
            out.extend(compose_rows(b, t, prefix, segments, std::slice::from_ref(d), keep, on_code)?);
        }
        return Ok(out);
    }
    compose_rows(b, t, prefix, segments, draws, keep, on_code)
}

/// [`compose`] of rows whose windows line up (one row, or fixed-length segments only).
fn compose_rows<B: Backend>(
    b: &mut B,
    t: &Transformer<B>,
    prefix: &[u32],
    segments: &[SegmentPlan],
    draws: &[SequenceDraw],
    keep: usize,
    on_code: &mut dyn FnMut(usize, &[Vec<u32>]) -> bool,
) -> Result<Vec<ComposedCodes>> {
    let cap = t.config.block_size - 1;
    let rows = draws.len();
    let mut codes = vec![prefix.to_vec(); rows];
    let mut spans = Vec::with_capacity(segments.len());
    let mut windows = Vec::new();
    // Draws consumed so far: each window continues the stream where the last one stopped.
    let mut drawn: u32 = 0;
    let mut len = prefix.len();
    for (si, seg) in segments.iter().enumerate() {
        let start = len;
        loop {
            let produced = len - start;
            let context = len - keep.min(len)..len;
            let room = cap - context.len();
            let seqs: Vec<SequenceDraw> = draws
                .iter()
                .map(|d| {
                    // Fixed: exactly n codes. Free: END decides after `min_tokens`, at most the cap.
                    let (target, min_free) = match seg.codes {
                        Some(n) => (n, n),
                        None => (d.options.max_tokens.unwrap_or(cap), d.options.min_tokens.max(1)),
                    };
                    let this = room.min(target - produced);
                    let min_tokens = min_free.saturating_sub(produced).min(this);
                    SequenceDraw { options: SampleOptions { min_tokens, max_tokens: Some(this), ..d.options.clone() }, stream: d.stream }
                })
                .collect();
            let this = seqs[0].options.max_tokens.unwrap_or(room);
            let ctx: Vec<u32> = codes.iter().flat_map(|c| c[context.clone()].iter().copied()).collect();
            let win = Window { prefix: &ctx, first_step: drawn };
            let conds = vec![seg.cond.clone(); rows];
            let base = &codes;
            let mut step_done = Vec::new();
            let mut on_step = |_: usize, new: &[Vec<u32>]| {
                let so_far: Vec<Vec<u32>> = base.iter().zip(new).map(|(c, n)| c.iter().chain(n).copied().collect()).collect();
                on_code(si, &so_far)
            };
            let got = generate_window(b, t, &conds, &seqs, &win, &mut step_done, &mut on_step)?;
            // Rows in step: all fixed (none ends early), or a single row.
            let n = got[0].len();
            let ended = n < this;
            drawn = drawn.saturating_add(n as u32 + ended as u32);
            for (c, g) in codes.iter_mut().zip(&got) {
                c.extend_from_slice(g);
            }
            windows.push(WindowSpan { segment: si, context, new: len..len + n });
            len += n;
            let target = seg.codes.unwrap_or_else(|| draws[0].options.max_tokens.unwrap_or(cap));
            if ended || len - start >= target {
                break;
            }
        }
        spans.push(start..len);
    }
    Ok(codes.into_iter().map(|codes| ComposedCodes { codes, prefix: prefix.len(), segments: spans.clone(), windows: windows.clone() }).collect())
}
