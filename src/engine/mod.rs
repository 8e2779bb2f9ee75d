//! The text-to-motion pipeline as a library: load a bundle once, then generate motions from text.
//!
//! ```no_run
//! use attt2m::engine::{Engine, EngineOptions, GenerateOptions};
//! let mut engine = Engine::open("attt2m-humanml3d.safetensors".as_ref(), &EngineOptions::default())?;
//! let out = engine.generate(&["a person walks in a circle clockwise"], &GenerateOptions::default())?;
//! attt2m::io::motion::export(&out.motions[0].motion, "walk.bvh".as_ref(), &out.motions[0].text)?;
//! # Ok::<(), attt2m::Error>(())
//! ```

use crate::backend::{Backend, GpuBackend};
use crate::gpu::{Gpu, WeightDType};
use crate::io::motion::joints::{denormalize, Motion};
use crate::io::tokenizer::ClipTokenizer;
use crate::io::weights::WeightStore;
use crate::model::clip::ClipText;
use crate::model::sampler::{generate_timed, SampleOptions};
use crate::model::transformer::Transformer;
use crate::model::vqvae::VqVae;
use crate::{Error, Result, Tensor};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How to open an engine on the GPU.
#[derive(Clone, Debug, Default)]
pub struct EngineOptions {
    /// Adapter name substring (None: `$ATTT2M_ADAPTER`, else the best adapter).
    pub adapter: Option<String>,
    /// Store weights as f16 on the device (half the memory and bandwidth, f32 accumulation).
    pub f16: bool,
    /// A HuggingFace `tokenizer.json` instead of the embedded CLIP tokenizer.
    pub tokenizer: Option<std::path::PathBuf>,
}

mod batch;
mod eval;
pub use batch::DEFAULT_MAX_ROWS;

/// How to generate.
#[derive(Clone, Debug)]
pub struct GenerateOptions {
    /// Sampling: greedy or seeded multinomial, temperature, top-k, length bounds.
    pub sampling: SampleOptions,
    /// Samples per text (each its own draw stream).
    pub samples: usize,
    /// Rows (prompt × sample) per device batch; None sizes batches from the device's free
    /// memory ([`Engine::rows_per_batch`]). Results do not depend on it: row r draws from the
    /// stream of (seed, r) in whichever batch it runs.
    pub batch_size: Option<usize>,
}

impl Default for GenerateOptions {
    fn default() -> Self {
        GenerateOptions { sampling: SampleOptions::default(), samples: 1, batch_size: None }
    }
}

/// One generated motion.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The prompt.
    pub text: String,
    /// Index of the prompt in the request.
    pub prompt: usize,
    /// Sample number for this prompt.
    pub sample: usize,
    /// Whether the prompt was cut to CLIP's 77 tokens.
    pub truncated: bool,
    /// The motion codes (END excluded).
    pub codes: Vec<u32>,
    /// The prompt's 77 CLIP token ids.
    pub tokens: Vec<u32>,
    /// The prompt's CLIP word features `[77, width]` (for attention maps).
    pub word_features: Tensor,
    /// De-normalized features, joints, fps and skeleton.
    pub motion: Motion,
}

/// Wall time of each phase of a request (summed over its batches).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct PhaseTimes {
    /// Tokenization.
    pub tokenize: Duration,
    /// CLIP text tower (all prompts in one batch).
    pub clip: Duration,
    /// Autoregressive sampling (all sequences in one batch).
    pub sample: Duration,
    /// Sampling steps run (per batch the longest sequence's length plus the END step, summed).
    pub steps: usize,
    /// When each sampling step's ids reached the host, from the start of its batch's sampling
    /// (the first includes the prefill); differences give the cost of a step at each sequence
    /// length. The last batch's.
    pub step_done: Vec<Duration>,
    /// VQ decoder.
    pub decode: Duration,
    /// De-normalization and joint recovery.
    pub joints: Duration,
}

impl PhaseTimes {
    /// Adds another batch's times (`step_done` becomes that batch's).
    pub fn add(&mut self, o: &PhaseTimes) {
        self.tokenize += o.tokenize;
        self.clip += o.clip;
        self.sample += o.sample;
        self.steps += o.steps;
        self.step_done.clone_from(&o.step_done);
        self.decode += o.decode;
        self.joints += o.joints;
    }
}

/// The result of [`Engine::generate`].
#[derive(Clone, Debug)]
pub struct Generation {
    /// One entry per (prompt, sample), prompt-major.
    pub motions: Vec<Generated>,
    /// Where the time went.
    pub times: PhaseTimes,
}

/// A loaded AttT2M: tokenizer, CLIP text tower, transformer, VQ-VAE and feature statistics on
/// one backend. Load once, generate many times.
pub struct Engine<B: Backend> {
    /// The backend (device) everything lives on.
    pub backend: B,
    tokenizer: ClipTokenizer,
    clip: ClipText<B>,
    transformer: Transformer<B>,
    vqvae: VqVae<B>,
    mean: Tensor,
    std: Tensor,
    /// Metadata of the bundle.
    pub metadata: std::collections::BTreeMap<String, String>,
    /// Time it took to read and upload the weights.
    pub load_time: Duration,
}

impl Engine<GpuBackend> {
    /// Opens a bundle (`attt2m convert … --out BUNDLE` or `attt2m synth`) on the GPU.
    pub fn open(path: &Path, opts: &EngineOptions) -> Result<Self> {
        let t = Instant::now();
        let store = WeightStore::open(path)?;
        let gpu = Arc::new(Gpu::new(opts.adapter.as_deref())?);
        let dtype = if opts.f16 { WeightDType::F16 } else { WeightDType::F32 };
        let tokenizer = match &opts.tokenizer {
            Some(p) => ClipTokenizer::from_file(p)?,
            None => ClipTokenizer::embedded()?,
        };
        // The kernels `attt2m tune` measured fastest on this adapter and build, else its profile's.
        let mut e = Engine::load(crate::diag::tune::backend(gpu, dtype)?, &store, tokenizer)?;
        e.backend.gpu.wait()?;
        e.load_time = t.elapsed();
        Ok(e)
    }
}

impl<B: Backend> Engine<B> {
    /// Builds an engine on `backend` from a bundle already in memory.
    pub fn load(mut backend: B, store: &WeightStore, tokenizer: ClipTokenizer) -> Result<Self> {
        let t = Instant::now();
        for key in ["mean", "std"] {
            if !store.contains(key) {
                return Err(Error::format(
                    &store.path,
                    format!("not a bundle: no `{key}` tensor (feature statistics). Build one with `attt2m convert --vqvae … --transformer … --clip … --mean Mean.npy --std Std.npy --out BUNDLE`"),
                ));
            }
        }
        let clip = ClipText::load(&mut backend, store)?;
        let transformer = Transformer::load(&mut backend, store)?;
        let vqvae = VqVae::load(&mut backend, store)?;
        let c = vqvae.config().channels;
        let mean = store.f32_shaped("mean", &[c])?;
        let std = store.f32_shaped("std", &[c])?;
        if transformer.config.num_vq != vqvae.config().nb_code {
            return Err(Error::format(
                &store.path,
                format!("the transformer predicts {} codes but the VQ-VAE codebook has {}", transformer.config.num_vq, vqvae.config().nb_code),
            ));
        }
        Ok(Engine { backend, tokenizer, clip, transformer, vqvae, mean, std, metadata: store.metadata.clone(), load_time: t.elapsed() })
    }

    /// The tokenizer (for attention-map labels and the `tokenize` command).
    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.tokenizer
    }

    /// The motion-word cross-attention maps of a generated motion: one `[codes, 77]` map per
    /// cross-attention block, averaged over heads, with the token strings for the rows.
    pub fn attention_maps(&mut self, g: &Generated) -> Result<(Vec<Tensor>, Vec<String>)> {
        let maps = self.transformer.cross_attention_maps(&mut self.backend, &g.word_features, &g.codes)?;
        Ok((maps, self.tokenizer.token_strings(&g.tokens)))
    }

    /// Generates `opts.samples` motions for each text, in batches of
    /// [`Engine::rows_per_batch`] rows (all of them in one batch where they fit).
    pub fn generate<S: AsRef<str>>(&mut self, texts: &[S], opts: &GenerateOptions) -> Result<Generation> {
        let mut all = Generation { motions: Vec::new(), times: PhaseTimes::default() };
        for rows in self.batches(texts.len(), opts)? {
            let g = self.generate_rows(texts, opts, rows)?;
            all.times.add(&g.times);
            all.motions.extend(g.motions);
        }
        Ok(all)
    }

    /// Generates request rows `rows` (row = prompt × `opts.samples` + sample) in one batch:
    /// what [`Engine::generate`] gives for those rows, for callers that write each batch's
    /// motions as it comes (see [`Engine::batches`]).
    pub fn generate_rows<S: AsRef<str>>(&mut self, texts: &[S], opts: &GenerateOptions, rows: std::ops::Range<usize>) -> Result<Generation> {
        let samples = opts.samples;
        let total = texts.len().checked_mul(samples).ok_or_else(|| Error::invalid("too many motions in one request"))?;
        if samples == 0 || rows.is_empty() || rows.end > total {
            return Err(Error::invalid(format!("rows {rows:?} are not within the request's {total} rows")));
        }
        let prompts = rows.start / samples..(rows.end - 1) / samples + 1;
        let mut times = PhaseTimes::default();
        let t = Instant::now();
        let mut tokens = Vec::with_capacity(prompts.len());
        let mut truncated = Vec::with_capacity(prompts.len());
        for text in &texts[prompts.clone()] {
            let (ids, cut) = self.tokenizer.encode(text.as_ref())?;
            tokens.push(ids);
            truncated.push(cut);
        }
        times.tokenize = t.elapsed();

        let t = Instant::now();
        let (word, sentence) = self.clip.embed(&mut self.backend, &tokens)?;
        times.clip = t.elapsed();

        let (ctx, w) = (word.shape[1], word.shape[2]);
        let e = sentence.shape[1];
        let mut conds = Vec::with_capacity(rows.len());
        for row in rows.clone() {
            let p = row / samples - prompts.start;
            let wp = Tensor::new(vec![ctx, w], word.data[p * ctx * w..(p + 1) * ctx * w].to_vec())?;
            let sp = Tensor::new(vec![e], sentence.data[p * e..(p + 1) * e].to_vec())?;
            conds.push((wp, sp));
        }
        let t = Instant::now();
        let codes = generate_timed(&mut self.backend, &self.transformer, &conds, &opts.sampling, rows.start as u32, &mut times.step_done)?;
        times.sample = t.elapsed();
        times.steps = codes.iter().map(|c| c.len()).max().unwrap_or(0) + 1;

        let t = Instant::now();
        let feats = self.vqvae.decode_batch(&mut self.backend, &codes)?;
        times.decode = t.elapsed();

        let t = Instant::now();
        let mut motions = Vec::with_capacity(codes.len());
        for ((row, (c, f)), (word_features, _)) in rows.zip(codes.into_iter().zip(feats)).zip(conds) {
            let (prompt, sample) = (row / samples, row % samples);
            let raw = denormalize(&f, &self.mean, &self.std)?;
            let motion = Motion::from_features(raw)?;
            let k = prompt - prompts.start;
            motions.push(Generated { text: texts[prompt].as_ref().to_string(), prompt, sample, truncated: truncated[k], codes: c, tokens: tokens[k].clone(), word_features, motion });
        }
        times.joints = t.elapsed();
        Ok(Generation { motions, times })
    }
}
