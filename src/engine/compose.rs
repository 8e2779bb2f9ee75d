//! Long motions through the engine: a script of prompts with durations becomes one continuous
//! motion ([`Engine::compose`]), optionally continuing a given clip or code prefix. The codes
//! come from [`crate::model::compose`] (one window per segment and per slide); the whole
//! sequence is decoded at once ([`VqVae::decode_long`](crate::model::vqvae::VqVae::decode_long)),
//! so segments meet without a decoding seam.

use super::{Engine, Hooks, Length, Phase, PhaseTimes, Progress};
use crate::backend::Backend;
use crate::io::motion::joints::{denormalize, normalize, Motion};
use crate::model::compose::{compose, SegmentPlan, WindowSpan, DEFAULT_KEEP};
use crate::model::sampler::{SampleOptions, SequenceDraw};
use crate::{Error, Result, Tensor};
use std::collections::BTreeMap;
use std::ops::Range;
use std::time::Instant;

/// Codes per decoder (and encoder) window of a long motion, plus the receptive radius each
/// side: 256 codes are 1024 frames, ~30 MB of decoder activations at the released sizes.
pub const DEFAULT_DECODE_CHUNK: usize = 256;

/// One prompt of a script and how long it lasts.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// The prompt.
    pub text: String,
    /// Its length (rounded to whole codes); None: END decides (within the sampling options'
    /// `min_tokens`/`max_tokens`, at most one window).
    pub length: Option<Length>,
}

impl Segment {
    /// A segment of `text` lasting `length`.
    pub fn new(text: impl Into<String>, length: Option<Length>) -> Self {
        Segment { text: text.into(), length }
    }

    /// Parses `TEXT#SECONDS` (`TEXT#` or plain `TEXT`: END decides), as MoMask's `text#len`
    /// files; the text is what precedes the last `#`.
    pub fn parse(spec: &str) -> Result<Segment> {
        let (text, secs) = match spec.rsplit_once('#') {
            Some((t, s)) => (t.trim(), s.trim()),
            None => (spec.trim(), ""),
        };
        let shown = crate::io::tokenizer::preview(spec);
        if text.is_empty() {
            return Err(Error::option("compose", format!("`{shown}`: no text before `#` (expected TEXT#SECONDS)")));
        }
        if let Err(why) = crate::io::tokenizer::check_text(text) {
            return Err(Error::option("compose", format!("`{shown}`: the text {why}")));
        }
        let length = if secs.is_empty() {
            None
        } else {
            match secs.parse::<f32>() {
                Ok(s) if s.is_finite() && s > 0.0 => Some(Length::Seconds(s)),
                _ => return Err(Error::option("compose", format!("`{shown}`: `{}` after `#` is not a positive number of seconds (expected TEXT#SECONDS, or TEXT# to let END decide)", crate::io::tokenizer::preview(secs)))),
            }
        };
        Ok(Segment { text: text.to_string(), length })
    }
}

/// What a composition starts from.
#[derive(Clone, Debug, Default)]
pub enum Prefix {
    /// Nothing: the first segment starts the motion.
    #[default]
    None,
    /// These codes (a previous generation's `codes`, or `attt2m encode`'s).
    Codes(Vec<u32>),
    /// A clip of dataset features `[T, 263 or 251]` (de-normalised, as `joints --features` takes):
    /// normalised with the bundle's statistics and encoded by the VQ-VAE.
    Clip(Tensor),
}

/// How to compose.
#[derive(Clone, Debug)]
pub struct ComposeOptions {
    /// Draws (greedy or seeded, temperature, top-k); `min_tokens`/`max_tokens` bound the
    /// free-length segments only.
    pub sampling: SampleOptions,
    /// Motions to make (sample k draws from stream k of the seed).
    pub samples: usize,
    /// Codes kept as context when the window slides or the text changes
    /// ([`crate::model::compose::DEFAULT_KEEP`]).
    pub keep: usize,
    /// Where the motion starts.
    pub prefix: Prefix,
    /// Codes per decoder window ([`DEFAULT_DECODE_CHUNK`]); the result does not depend on it.
    pub decode_chunk: usize,
    /// Samples per device batch where every segment has a fixed length (their windows line up;
    /// free-length scripts run one sample at a time); None: as the device's memory allows
    /// ([`Engine::rows_per_batch`]). The result does not depend on it.
    pub batch_size: Option<usize>,
}

impl Default for ComposeOptions {
    fn default() -> Self {
        ComposeOptions { sampling: SampleOptions::default(), samples: 1, keep: DEFAULT_KEEP, prefix: Prefix::None, decode_chunk: DEFAULT_DECODE_CHUNK, batch_size: None }
    }
}

/// One segment of a composed motion.
#[derive(Clone, Debug)]
pub struct ComposedSegment {
    /// Its prompt.
    pub text: String,
    /// Whether the prompt was cut to CLIP's 77 tokens.
    pub truncated: bool,
    /// The prompt's CLIP token ids.
    pub tokens: Vec<u32>,
    /// The prompt's CLIP word features `[77, width]`.
    pub word_features: Tensor,
    /// Its codes, as indices into [`Composed::codes`].
    pub codes: Range<usize>,
    /// Its frames, as indices into the motion's frames.
    pub frames: Range<usize>,
    /// The windows that sampled it (more than one where the window slid).
    pub windows: Vec<WindowSpan>,
}

/// One composed motion.
#[derive(Clone, Debug)]
pub struct Composed {
    /// Sample number.
    pub sample: usize,
    /// The whole code sequence: the prefix, then each segment's codes.
    pub codes: Vec<u32>,
    /// The prefix's codes (indices into `codes`).
    pub prefix: Range<usize>,
    /// The segments, in order.
    pub segments: Vec<ComposedSegment>,
    /// The motion decoded from every code in one piece (the prefix's frames are the VQ-VAE's
    /// reconstruction of the clip).
    pub motion: Motion,
}

impl Composed {
    /// The motion after the prefix (for a continuation, what has not been played yet): the tail
    /// of the whole decode, so it joins the prefix's frames without a seam.
    pub fn new_frames(&self) -> Result<Motion> {
        self.motion.tail(self.segments.first().map_or(self.motion.num_frames(), |s| s.frames.start))
    }

    /// Frames where a segment starts after another segment or the prefix (text switches).
    pub fn boundaries(&self) -> Vec<usize> {
        self.segments.iter().map(|s| s.frames.start).filter(|&f| f > 0).collect()
    }
    /// Frames where the window slid within a segment (same text, fresh window).
    pub fn slides(&self, frames_per_code: usize) -> Vec<usize> {
        self.segments.iter().flat_map(|s| s.windows.iter().skip(1).map(|w| w.new.start * frames_per_code)).collect()
    }
}

/// The result of [`Engine::compose`].
#[derive(Clone, Debug)]
pub struct Composition {
    /// One motion per sample.
    pub motions: Vec<Composed>,
    /// Where the time went (`steps`: codes sampled).
    pub times: PhaseTimes,
}

/// Where a composition stands after one code (in [`Progress::segment`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SegmentProgress {
    /// The segment being sampled (0-based).
    pub index: usize,
    /// Segments in the script.
    pub count: usize,
}

impl<B: Backend> Engine<B> {
    /// Codes of a clip of dataset features `[T, C]` (de-normalised): normalised with the
    /// bundle's statistics, then encoded (`⌊T / 4⌋` codes).
    pub fn encode_clip(&mut self, features: &Tensor) -> Result<Vec<u32>> {
        let m = self.model.clone();
        let c = m.vqvae.config().channels;
        let f = match features.shape.as_slice() {
            [t, ch] | [1, t, ch] if *ch == c => features.clone().reshape(&[*t, c])?,
            s => return Err(Error::invalid(format!("clip: expected dataset features of shape (T, {c}) for this bundle ({}), got {s:?}", m.vqvae.config().dataset))),
        };
        if let Some(i) = f.data.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(format!("clip: non-finite value {} at frame {}, channel {}", f.data[i], i / c, i % c)));
        }
        let x = normalize(&f, &m.mean, &m.std)?;
        m.vqvae.encode_long(&mut self.backend, &x, DEFAULT_DECODE_CHUNK)
    }

    /// Decodes any number of codes to a motion (de-normalised, joints recovered), in decoder
    /// windows of `chunk` codes ([`VqVae::decode_long`](crate::model::vqvae::VqVae::decode_long)).
    pub fn decode_motion(&mut self, codes: &[u32], chunk: usize) -> Result<Motion> {
        let m = self.model.clone();
        let f = m.vqvae.decode_long(&mut self.backend, codes, chunk)?;
        Motion::from_features(denormalize(&f, &m.mean, &m.std)?)
    }

    /// Composes `segments` into `opts.samples` continuous motions.
    pub fn compose(&mut self, segments: &[Segment], opts: &ComposeOptions) -> Result<Composition> {
        self.compose_with(segments, opts, &mut Hooks::default())
    }

    /// [`Engine::compose`] reporting every code to `hooks` ([`Progress::segment`] says which
    /// segment; `codes` holds the motion so far, prefix included) and stopping with
    /// [`Error::Cancelled`] when they say so.
    pub fn compose_with(&mut self, segments: &[Segment], opts: &ComposeOptions, hooks: &mut Hooks<'_>) -> Result<Composition> {
        if hooks.cancelled() {
            return Err(Error::Cancelled);
        }
        if segments.is_empty() {
            return Err(Error::invalid("a composition needs at least one segment"));
        }
        if opts.samples == 0 {
            return Err(Error::option("samples", "samples must be at least 1"));
        }
        let m = self.model.clone();
        let cap = m.transformer.config.block_size - 1;
        crate::model::compose::check_keep(opts.keep, cap)?;
        crate::model::sampler::max_codes(&opts.sampling, cap)?;
        let classes = self.model.transformer.config.classes();
        if opts.sampling.top_k > classes {
            return Err(Error::option("top_k", format!("top-k {} exceeds the model's {classes} classes", opts.sampling.top_k)));
        }
        let lengths: Vec<Option<usize>> = segments
            .iter()
            .enumerate()
            .map(|(i, s)| s.length.map(|l| self.segment_codes(l).map_err(|e| Error::option("length", format!("segment {i} (`{}`): {e}", crate::io::tokenizer::preview(&s.text))))).transpose())
            .collect::<Result<_>>()?;
        let mut times = PhaseTimes::default();
        self.check_host_memory(&lengths, opts)?;
        let prefix = match &opts.prefix {
            Prefix::None => Vec::new(),
            Prefix::Codes(c) => c.clone(),
            Prefix::Clip(f) => self.encode_clip(f)?,
        };

        // Each distinct prompt through the tokenizer and CLIP once.
        let t = Instant::now();
        let mut unique: BTreeMap<&str, usize> = BTreeMap::new();
        for s in segments {
            let n = unique.len();
            unique.entry(s.text.as_str()).or_insert(n);
        }
        let mut texts = vec![""; unique.len()];
        for (&text, &i) in &unique {
            texts[i] = text;
        }
        let mut tokens = Vec::with_capacity(texts.len());
        let mut truncated = Vec::with_capacity(texts.len());
        for text in &texts {
            crate::io::tokenizer::check_text(text).map_err(|why| Error::option("text", format!("segment text {:?} {why}", crate::io::tokenizer::preview(text))))?;
            let (ids, cut) = m.tokenizer.encode(text)?;
            tokens.push(ids);
            truncated.push(cut);
        }
        times.tokenize = t.elapsed();
        let all = 0..opts.samples;
        hooks.phase(Phase::Tokenize, 0, 1, &all, opts.samples, None)?;
        let t = Instant::now();
        let mut conds = Vec::with_capacity(texts.len());
        let watching = hooks.watching();
        for chunk in tokens.chunks(super::DEFAULT_MAX_ROWS) {
            let mut watch = |step: usize, steps: usize| hooks.phase(Phase::Text, step, steps, &all, opts.samples, None);
            let (word, sentence) = m.clip.embed_watched(&mut self.backend, chunk, watching.then_some(&mut watch as _))?;
            let (ctx, w, e) = (word.shape[1], word.shape[2], sentence.shape[1]);
            for p in 0..chunk.len() {
                let wp = Tensor::new(vec![ctx, w], word.data[p * ctx * w..(p + 1) * ctx * w].to_vec())?;
                let sp = Tensor::new(vec![e], sentence.data[p * e..(p + 1) * e].to_vec())?;
                conds.push((wp, sp));
            }
        }
        times.clip = t.elapsed();
        let index: Vec<usize> = segments.iter().map(|s| unique[s.text.as_str()]).collect();
        let plans: Vec<SegmentPlan> = index.iter().zip(&lengths).map(|(&i, &codes)| SegmentPlan { cond: &conds[i], codes }).collect();
        let free_max = opts.sampling.max_tokens.unwrap_or(cap);
        let max_steps = lengths.iter().map(|l| l.unwrap_or(free_max)).sum::<usize>();

        let mut motions = Vec::with_capacity(opts.samples);
        // Samples of a script of fixed lengths run as one batch (their windows line up).
        let batching = super::GenerateOptions { batch_size: opts.batch_size, ..Default::default() };
        let per = self.rows_per_batch(opts.samples, &batching)?;
        let per = if lengths.iter().all(Option::is_some) { per } else { 1 };
        let fpc = m.vqvae.config().frames_per_code();
        for first in (0..opts.samples).step_by(per) {
            let batch = first..(first + per).min(opts.samples);
            let t = Instant::now();
            let draws: Vec<SequenceDraw> = batch.clone().map(|s| SequenceDraw { options: opts.sampling.clone(), stream: s as u32 }).collect();
            let count = segments.len();
            let mut on_code = |index: usize, codes: &[Vec<u32>]| {
                let step = codes[0].len().saturating_sub(prefix.len() + 1);
                hooks.step(&Progress { phase: super::Phase::Sampling, step, max_steps, rows: batch.clone(), total_rows: opts.samples, codes, segment: Some(SegmentProgress { index, count }) })
            };
            let composed = compose(&mut self.backend, &m.transformer, &prefix, &plans, &draws, opts.keep, &mut on_code)?;
            times.sample += t.elapsed();
            for (sample, composed) in batch.clone().zip(composed) {
                times.steps += composed.codes.len() - composed.prefix;
                let t = Instant::now();
                let one = sample..sample + 1;
                let mut watch = |step: usize, steps: usize| hooks.phase(Phase::Decode, step, steps, &one, opts.samples, None);
                let f = m.vqvae.decode_long_watched(&mut self.backend, &composed.codes, opts.decode_chunk, watching.then_some(&mut watch as _))?;
                times.decode += t.elapsed();
                let t = Instant::now();
                let motion = Motion::from_features(denormalize(&f, &m.mean, &m.std)?)?;
                times.joints += t.elapsed();
                let segs = composed
                    .segments
                    .iter()
                    .enumerate()
                    .map(|(k, r)| {
                        let i = index[k];
                        ComposedSegment {
                            text: segments[k].text.clone(),
                            truncated: truncated[i],
                            tokens: tokens[i].clone(),
                            word_features: conds[i].0.clone(),
                            codes: r.clone(),
                            frames: r.start * fpc..r.end * fpc,
                            windows: composed.windows.iter().filter(|w| w.segment == k).cloned().collect(),
                        }
                    })
                    .collect();
                motions.push(Composed { sample, prefix: 0..composed.prefix, codes: composed.codes, segments: segs, motion });
            }
        }
        Ok(Composition { motions, times })
    }

    /// Refuses up front (as a `length` option) a composition whose motions the host could not
    /// hold (features, joints and their copies, ~8 floats per channel and joint coordinate a
    /// frame, for every sample), instead of meeting the allocator or the OOM killer half-way.
    fn check_host_memory(&self, lengths: &[Option<usize>], opts: &ComposeOptions) -> Result<()> {
        let cap = self.model.transformer.config.block_size - 1;
        let prefix = match &opts.prefix {
            Prefix::None => 0,
            Prefix::Codes(c) => c.len(),
            Prefix::Clip(f) => f.shape.first().copied().unwrap_or(0) / 4 + 1,
        };
        let free = opts.sampling.max_tokens.unwrap_or(cap);
        let codes = lengths.iter().fold(prefix as u64, |n, l| n.saturating_add(l.unwrap_or(free) as u64));
        let frames = codes.saturating_mul(self.model.frames_per_code() as u64);
        let per_frame = 8 * 4 * (self.model.vqvae.config().channels + 7 * self.model.vqvae.config().joints) as u64;
        let needed = frames.saturating_mul(per_frame).saturating_mul(opts.samples as u64);
        match crate::gpu::host_available() {
            Some(free) if needed > free => Err(Error::option(
                "length",
                format!(
                    "{} composed motion(s) of {codes} codes ({frames} frames) need about {} MB of host memory, {} MB are free: shorten the script or compose fewer samples",
                    opts.samples,
                    needed >> 20,
                    free >> 20
                ),
            )),
            _ => Ok(()),
        }
    }

    /// Whole codes of a motion or segment lasting `len` (at least one; longer than the window is
    /// fine for a segment, [`Engine::codes_for`] holds a single motion to the window).
    pub fn segment_codes(&self, len: Length) -> Result<usize> {
        let v = self.model.vqvae.config();
        let fpc = v.frames_per_code() as f64;
        let fps = crate::io::motion::Skeleton::for_dataset(v.dataset).fps as f64;
        let codes = match len {
            Length::Codes(n) => n as f64,
            Length::Frames(f) => (f as f64 / fpc).round(),
            Length::Seconds(s) if s.is_finite() && s > 0.0 => (s as f64 * fps / fpc).round(),
            Length::Seconds(s) => return Err(Error::option("length", format!("a length of {s} seconds is not a positive duration"))),
        };
        if !(1.0..=1e7).contains(&codes) {
            return Err(Error::option("length", format!("a length of {len} is {codes} codes; a motion has at least one (and at most 10^7)")));
        }
        Ok(codes as usize)
    }

    /// Refuses, before any work, a script whose attention picture
    /// ([`crate::io::attention_map::render_segments_png`]) would be past the size it allows; a
    /// free-length segment counts a whole window.
    #[cfg(feature = "gif")]
    pub fn check_attention_picture(&self, script: &[Segment]) -> Result<()> {
        let t = &self.model.transformer.config;
        let mut rows = Vec::with_capacity(script.len());
        for (k, s) in script.iter().enumerate() {
            let codes = match s.length {
                Some(l) => self.segment_codes(l)?,
                None => t.block_size - 1,
            };
            // The caption: "segment K: TEXT (codes A..B)".
            rows.push(crate::io::attention_map::panels_size(t.num_layers_cross, codes, self.words_and_frames().0, s.text.len() + 40 + k.to_string().len()));
        }
        crate::io::attention_map::check_size(rows)
    }

    /// The motion-word cross-attention maps of segment `k` of a composed motion, as it was
    /// sampled: each of its windows' codes with that window's context before them. One
    /// `[segment codes, 77]` map per cross-attention block, and the token strings.
    pub fn segment_attention(&mut self, c: &Composed, k: usize) -> Result<(Vec<Tensor>, Vec<String>)> {
        let seg = c.segments.get(k).ok_or_else(|| Error::invalid(format!("segment {k} of {}", c.segments.len())))?;
        let m = self.model.clone();
        let mut maps: Vec<Vec<f32>> = Vec::new();
        let mut words = 0;
        for w in &seg.windows {
            let got = m.transformer.cross_attention_maps(&mut self.backend, &seg.word_features, &c.codes[w.context.start..w.new.end])?;
            maps.resize(got.len(), Vec::new());
            for (acc, t) in maps.iter_mut().zip(&got) {
                words = t.shape[1];
                acc.extend_from_slice(&t.data[w.context.len() * words..]);
            }
        }
        let n = seg.codes.len();
        let maps = maps.into_iter().map(|d| Tensor::new(vec![n, words], d)).collect::<Result<_>>()?;
        Ok((maps, m.tokenizer.token_strings(&seg.tokens)))
    }
}
