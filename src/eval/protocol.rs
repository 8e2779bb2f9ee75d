//! The evaluation loop of `GPT_eval_multi.py` / `VQ_eval.py` (`evaluation_transformer_test`,
//! `evaluation_vqvae`): per repetition, the test split shuffled into batches of 32 (the last
//! partial batch dropped), each batch drawn, sorted by caption length, its motions generated
//! (or reconstructed by the VQ-VAE) and scored by the evaluator; R-precision and matching score
//! within each batch, FID and Diversity over the whole split, MultiModality optionally; the
//! repetitions summarized by mean and 95% confidence interval.
//!
//! Everything random comes from `--seed`: the shuffle, each item's caption and crop, the
//! sampler's draws and the metric's index pairs, each from its own derived stream, so the same
//! seed gives the same numbers.

use super::dataset::{sample, Sample, TestSplit};
use super::metrics::{self, mean_ci};
use super::words::WordVectorizer;
use crate::backend::Backend;
use crate::engine::Engine;
use crate::model::evaluator::Evaluator;
use crate::model::sampler::SampleOptions;
use crate::{Error, Result, Rng, Tensor};
use std::time::Instant;

/// Texts per batch (the official loader's; R-precision ranks within a batch).
pub const BATCH: usize = 32;
/// R-precision is reported at top 1, 2 and 3.
pub const TOP_K: usize = 3;
/// Generations per text for MultiModality.
pub const MM_GENERATIONS: usize = 30;
/// Pairs per text for MultiModality.
pub const MM_TIMES: usize = 10;
/// The code the official evaluation uses when the first draw is END (its `except` branch).
pub const END_FIRST_CODE: u32 = 1;

/// What is scored against the real motions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Motions generated from the captions (`GPT_eval_multi.py`).
    Generated,
    /// VQ-VAE reconstructions of the real motions (`VQ_eval.py`).
    VqReconstruction,
}

/// How to evaluate.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Repetitions (20 in the paper).
    pub repeats: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Also compute MultiModality (30 generations per text; the released code has it off).
    pub mm: bool,
    /// Generated motions or VQ reconstructions.
    pub mode: Mode,
    /// Score only the first this many batches of each repetition (a quick check; Table 1 uses
    /// all of them).
    pub max_batches: Option<usize>,
}

/// One row of Table 1 for one repetition.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Row {
    /// Top-1, 2, 3 R-precision (fractions).
    pub r_precision: [f64; TOP_K],
    /// FID against the real motions (None for the real row).
    pub fid: Option<f64>,
    /// MM-Dist: the mean distance of matched text and motion embeddings.
    pub matching_score: f64,
    /// Diversity (None when the split has too few texts: the official function needs more than
    /// 100).
    pub diversity: Option<f64>,
    /// MultiModality (with `mm`, generated rows only).
    pub multimodality: Option<f64>,
}

/// One repetition.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Repeat {
    /// The real motions' row.
    pub real: Row,
    /// The generated (or reconstructed) motions' row.
    pub generated: Row,
    /// Texts scored (batches × 32).
    pub texts: usize,
    /// Sequences whose first draw was END (given the official single code instead).
    pub end_first: usize,
    /// Wall time of the repetition.
    pub seconds: f64,
    /// Of which generating (or reconstructing) and decoding motions.
    pub generate_seconds: f64,
    /// Of which the evaluator.
    pub evaluator_seconds: f64,
}

/// A mean with its 95% confidence half-width.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Stat {
    /// Mean over repetitions.
    pub mean: f64,
    /// 1.96 · std / √repeats.
    pub ci: f64,
}

impl Stat {
    fn of(values: &[f64]) -> Stat {
        let (mean, ci) = mean_ci(values);
        Stat { mean, ci }
    }

    fn of_some(values: Vec<Option<f64>>) -> Option<Stat> {
        values.into_iter().collect::<Option<Vec<f64>>>().filter(|v| !v.is_empty()).map(|v| Stat::of(&v))
    }
}

/// A row of Table 1 over all repetitions.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RowSummary {
    /// Top-1, 2, 3 R-precision.
    pub r_precision: [Stat; TOP_K],
    /// FID.
    pub fid: Option<Stat>,
    /// MM-Dist.
    pub matching_score: Stat,
    /// Diversity.
    pub diversity: Option<Stat>,
    /// MultiModality.
    pub multimodality: Option<Stat>,
}

impl RowSummary {
    fn of(rows: &[&Row]) -> RowSummary {
        RowSummary {
            r_precision: std::array::from_fn(|k| Stat::of(&rows.iter().map(|r| r.r_precision[k]).collect::<Vec<_>>())),
            fid: Stat::of_some(rows.iter().map(|r| r.fid).collect()),
            matching_score: Stat::of(&rows.iter().map(|r| r.matching_score).collect::<Vec<_>>()),
            diversity: Stat::of_some(rows.iter().map(|r| r.diversity).collect()),
            multimodality: Stat::of_some(rows.iter().map(|r| r.multimodality).collect()),
        }
    }
}

/// The result of [`run`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    /// What was scored.
    pub mode: Mode,
    /// The seed.
    pub seed: u64,
    /// The real motions over the repetitions.
    pub real: RowSummary,
    /// The generated (or reconstructed) motions over the repetitions.
    pub generated: RowSummary,
    /// Every repetition.
    pub repeats: Vec<Repeat>,
}

/// Progress of [`run`], for a progress bar.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Repetition (0-based).
    pub repeat: usize,
    /// Batches done in it.
    pub batch: usize,
    /// Batches per repetition.
    pub batches: usize,
    /// Set when the repetition just finished: its wall time.
    pub repeat_seconds: Option<f64>,
}

/// A stream of random numbers derived from `seed` and `tags` (independent streams per use).
pub fn derive_seed(seed: u64, tags: &[u64]) -> u64 {
    let mut h = Rng::new(seed).next_u64();
    for &t in tags {
        h = Rng::new(h ^ t.wrapping_mul(0xD6E8_FEB8_6659_FD93)).next_u64();
    }
    h
}

/// Stream tags of [`derive_seed`].
const DATA: u64 = 1;
const SAMPLER: u64 = 2;
const METRICS: u64 = 3;

/// A drawn batch as the evaluator takes it.
struct Batch {
    samples: Vec<Sample>,
    word_embs: Tensor,
    pos_ohot: Tensor,
    cap_lens: Vec<usize>,
    motions: Tensor,
    m_lens: Vec<usize>,
}

impl Batch {
    fn new(mut samples: Vec<Sample>, tokens: usize, word: usize, pos: usize, frames: usize, channels: usize) -> Result<Batch> {
        // collate_fn: sorted by caption length, longest first (a stable sort).
        samples.sort_by_key(|s| std::cmp::Reverse(s.sent_len));
        let n = samples.len();
        Ok(Batch {
            word_embs: Tensor::new(vec![n, tokens, word], samples.iter().flat_map(|s| s.word_embs.iter().copied()).collect())?,
            pos_ohot: Tensor::new(vec![n, tokens, pos], samples.iter().flat_map(|s| s.pos_ohot.iter().copied()).collect())?,
            cap_lens: samples.iter().map(|s| s.sent_len).collect(),
            motions: Tensor::new(vec![n, frames, channels], samples.iter().flat_map(|s| s.motion.iter().copied()).collect())?,
            m_lens: samples.iter().map(|s| s.m_length).collect(),
            samples,
        })
    }
}

/// Pads normalized motions `[frames_i, C]` to `[n, frames, C]`, each cut to `frames`: the batch
/// and each motion's length (`pred_len = min(cur_len, seq)`).
fn pad_motions(motions: &[Tensor], frames: usize, channels: usize) -> Result<(Tensor, Vec<usize>)> {
    let mut data = vec![0f32; motions.len() * frames * channels];
    let mut lens = Vec::with_capacity(motions.len());
    for (k, m) in motions.iter().enumerate() {
        let len = m.shape[0].min(frames);
        data[k * frames * channels..][..len * channels].copy_from_slice(&m.data[..len * channels]);
        lens.push(len);
    }
    Ok((Tensor::new(vec![motions.len(), frames, channels], data)?, lens))
}

fn to_f64(t: &Tensor) -> Vec<f64> {
    t.data.iter().map(|&v| v as f64).collect()
}

/// Runs the protocol: `engine` generates (or reconstructs), `evaluator` (on the same backend)
/// scores, `split` and `words` give the data, `mean`/`std` normalize the real motions (the
/// evaluator's statistics).
#[allow(clippy::too_many_arguments)] // the protocol's inputs, each distinct
pub fn run<B: Backend>(
    engine: &mut Engine<B>,
    evaluator: &Evaluator<B>,
    split: &TestSplit,
    words: &WordVectorizer,
    mean: &[f32],
    std: &[f32],
    opts: &EvalOptions,
    mut progress: impl FnMut(Progress),
) -> Result<Report> {
    let rules = split.rules;
    let cfg = evaluator.config;
    let c = rules.channels;
    if cfg.channels != c || engine.channels() != c {
        return Err(Error::invalid(format!(
            "channels disagree: the test split has {c}-d motions, the evaluator takes {}, the model makes {}",
            cfg.channels,
            engine.channels()
        )));
    }
    if words.glove.dim() != cfg.word {
        return Err(Error::invalid(format!("the word vectors are {}-d but the evaluator's text encoder takes {}", words.glove.dim(), cfg.word)));
    }
    if mean.len() != c || std.len() != c {
        return Err(Error::invalid(format!("the normalization statistics have {} and {} channels, the motions {c}", mean.len(), std.len())));
    }
    if let Some(k) = std.iter().position(|&s| s == 0.0 || !s.is_finite()) {
        return Err(Error::invalid(format!("std is {} at channel {k}: cannot normalize", std[k])));
    }
    let batches = (split.items.len() / BATCH).min(opts.max_batches.unwrap_or(usize::MAX));
    if batches == 0 {
        return Err(Error::invalid(format!("the test split keeps {} motions, fewer than one batch of {BATCH} (the official loader drops a partial batch)", split.items.len())));
    }
    let frames = rules.max_motion_length;
    let draws = if opts.mm && opts.mode == Mode::Generated { MM_GENERATIONS } else { 1 };
    let mut repeats = Vec::with_capacity(opts.repeats);
    for r in 0..opts.repeats {
        let start = Instant::now();
        let (mut gen_time, mut eval_time) = (0.0, 0.0);
        let mut rng = Rng::new(derive_seed(opts.seed, &[DATA, r as u64]));
        let mut order: Vec<usize> = (0..split.items.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let (mut real_hits, mut gen_hits) = ([0usize; TOP_K], [0usize; TOP_K]);
        let (mut real_match, mut gen_match) = (0.0, 0.0);
        let (mut real_emb, mut gen_emb, mut mm_emb) = (Vec::new(), Vec::new(), Vec::new());
        let mut end_first = 0;
        for (bi, idx) in order.chunks_exact(BATCH).take(batches).enumerate() {
            let samples = idx.iter().map(|&i| sample(&split.items[i], &rules, words, mean, std, &mut rng)).collect::<Result<Vec<_>>>()?;
            let batch = Batch::new(samples, rules.tokens(), cfg.word, cfg.pos, frames, c)?;
            // The motions to score: `draws` generations (or one reconstruction) of the batch.
            let t = Instant::now();
            let mut sets = Vec::with_capacity(draws);
            for g in 0..draws {
                let motions = match opts.mode {
                    Mode::Generated => {
                        let texts: Vec<&str> = batch.samples.iter().map(|s| s.caption.as_str()).collect();
                        let sampling = SampleOptions { greedy: false, seed: derive_seed(opts.seed, &[SAMPLER, r as u64, bi as u64, g as u64]), temperature: 1.0, top_k: 0, min_tokens: 0, max_tokens: None };
                        let mut codes = engine.generate_codes(&texts, &sampling)?;
                        for cs in codes.iter_mut().filter(|cs| cs.is_empty()) {
                            *cs = vec![END_FIRST_CODE];
                            end_first += usize::from(g == 0);
                        }
                        engine.decode_features(&codes)?
                    }
                    Mode::VqReconstruction => {
                        let real = batch.samples.iter().map(|s| Tensor::new(vec![s.m_length, c], s.motion[..s.m_length * c].to_vec())).collect::<Result<Vec<_>>>()?;
                        engine.reconstruct_features(&real)?
                    }
                };
                sets.push(pad_motions(&motions, frames, c)?);
            }
            gen_time += t.elapsed().as_secs_f64();
            // The evaluator: the text embeddings once (the official computes them twice, alike),
            // the real motions and the first set in the same pass, further sets two per pass.
            let t = Instant::now();
            let b = &mut engine.backend;
            let text = evaluator.record_text(b, &batch.word_embs, &batch.pos_ohot, &batch.cap_lens)?;
            let (_, real) = evaluator.record_motion(b, &batch.motions, &batch.m_lens)?;
            let (_, first) = evaluator.record_motion(b, &sets[0].0, &sets[0].1)?;
            let got = b.read(&[&text, &real, &first])?;
            let (et, em_real, em_gen) = (to_f64(&got[0]), to_f64(&got[1]), to_f64(&got[2]));
            let mut set_embs = vec![em_gen.clone()];
            for pair in sets[1..].chunks(2) {
                let recorded = pair.iter().map(|(m, l)| Ok(evaluator.record_motion(b, m, l)?.1)).collect::<Result<Vec<_>>>()?;
                let refs: Vec<&B::T> = recorded.iter().collect();
                set_embs.extend(b.read(&refs)?.iter().map(to_f64));
            }
            eval_time += t.elapsed().as_secs_f64();
            let d = cfg.embedding;
            let (hits, m) = metrics::r_precision(&et, &em_real, d, TOP_K);
            real_hits.iter_mut().zip(&hits).for_each(|(a, h)| *a += h);
            real_match += m;
            let (hits, m) = metrics::r_precision(&et, &em_gen, d, TOP_K);
            gen_hits.iter_mut().zip(&hits).for_each(|(a, h)| *a += h);
            gen_match += m;
            real_emb.extend(em_real);
            gen_emb.extend(em_gen);
            if draws > 1 {
                // [text, generation, d], as the official `torch.cat(..., dim=1)`.
                for row in 0..BATCH {
                    for e in &set_embs {
                        mm_emb.extend_from_slice(&e[row * d..(row + 1) * d]);
                    }
                }
            }
            progress(Progress { repeat: r, batch: bi + 1, batches, repeat_seconds: None });
        }
        let d = cfg.embedding;
        let n = batches * BATCH;
        let mut mrng = Rng::new(derive_seed(opts.seed, &[METRICS, r as u64]));
        let times = metrics::diversity_times(n);
        let real = Row {
            r_precision: real_hits.map(|h| h as f64 / n as f64),
            fid: None,
            matching_score: real_match / n as f64,
            diversity: metrics::diversity(&real_emb, d, times, &mut mrng),
            multimodality: None,
        };
        let generated = Row {
            r_precision: gen_hits.map(|h| h as f64 / n as f64),
            fid: Some(metrics::fid(&real_emb, &gen_emb, d)?),
            matching_score: gen_match / n as f64,
            diversity: metrics::diversity(&gen_emb, d, times, &mut mrng),
            multimodality: if draws > 1 { metrics::multimodality(&mm_emb, draws, d, MM_TIMES, &mut mrng) } else { None },
        };
        let seconds = start.elapsed().as_secs_f64();
        repeats.push(Repeat { real, generated, texts: n, end_first, seconds, generate_seconds: gen_time, evaluator_seconds: eval_time });
        progress(Progress { repeat: r, batch: batches, batches, repeat_seconds: Some(seconds) });
    }
    let real = RowSummary::of(&repeats.iter().map(|r| &r.real).collect::<Vec<_>>());
    let generated = RowSummary::of(&repeats.iter().map(|r| &r.generated).collect::<Vec<_>>());
    Ok(Report { mode: opts.mode, seed: opts.seed, real, generated, repeats })
}
