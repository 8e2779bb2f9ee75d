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
use crate::gpu::{Gpu, RuntimeOptions, WeightDType};
use crate::io::motion::joints::{denormalize, Motion};
use crate::io::tokenizer::ClipTokenizer;
use crate::io::weights::WeightStore;
use crate::model::clip::ClipText;
use crate::model::sampler::{generate_window_ending, SampleOptions, SequenceDraw, Window};
use crate::model::transformer::Transformer;
use crate::model::vqvae::VqVae;
use crate::{Error, Result, Tensor};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How to open an engine on the GPU.
#[derive(Clone, Debug, Default)]
pub struct EngineOptions {
    /// Adapter name substring (None: the runtime's choice, else the best adapter).
    pub adapter: Option<String>,
    /// How the weights are stored on the device: as the bundle stores them, or f16 / f32.
    pub dtype: Dtype,
    /// A HuggingFace `tokenizer.json` instead of the embedded CLIP tokenizer.
    pub tokenizer: Option<std::path::PathBuf>,
    /// The runtime's knobs; None: [`RuntimeOptions::default`] (the environment is not read; a
    /// command line passes [`RuntimeOptions::from_env`]). `adapter` above, where given,
    /// overrides its adapter name.
    pub runtime: Option<RuntimeOptions>,
}

/// How a model's weights are stored on the device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Dtype {
    /// As the bundle stores them (an f16 bundle in f16, an f32 one in f32).
    #[default]
    FromBundle,
    /// f16 (half the memory and bandwidth, f32 accumulation).
    F16,
    /// f32 (an f16 bundle widened: twice the memory for the same values).
    F32,
}

mod batch;
mod compose;
mod eval;
mod progress;
pub use crate::model::compose::{WindowSpan, DEFAULT_KEEP};
pub use batch::DEFAULT_MAX_ROWS;
pub use compose::{ComposeOptions, Composed, ComposedSegment, Composition, Prefix, Segment, SegmentProgress, DEFAULT_DECODE_CHUNK};
pub use progress::{CancelToken, Hooks, Phase, Progress, RowFilter};

/// How to generate.
#[derive(Clone, Debug)]
pub struct GenerateOptions {
    /// Sampling: greedy or seeded multinomial, temperature, top-k, length bounds.
    pub sampling: SampleOptions,
    /// Samples per text (each its own draw stream).
    pub samples: usize,
    /// Rows (prompt × sample) per device batch; None sizes batches from the device's free
    /// memory ([`Engine::rows_per_batch`]). Results do not depend on it.
    pub batch_size: Option<usize>,
    /// Options of each prompt (empty, or one per prompt) over `sampling`: a prompt's motions
    /// depend only on the model, the prompt and its options (sample k of a prompt draws from
    /// stream k of its seed), never on the other prompts or on batch rows.
    pub per_prompt: Vec<PromptOptions>,
}

impl Default for GenerateOptions {
    fn default() -> Self {
        GenerateOptions { sampling: SampleOptions::default(), samples: 1, batch_size: None, per_prompt: Vec::new() }
    }
}

/// One prompt's own options; what is None comes from [`GenerateOptions::sampling`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PromptOptions {
    /// Seed of its draws.
    pub seed: Option<u64>,
    /// Argmax instead of drawing.
    pub greedy: Option<bool>,
    /// Softmax temperature.
    pub temperature: Option<f32>,
    /// Keep the k most likely codes (0 = all).
    pub top_k: Option<usize>,
    /// An exact length (END masked before it, forced at it); None: END decides.
    pub length: Option<Length>,
    /// END masked until this many codes (with no `length`).
    pub min_tokens: Option<usize>,
    /// At most this many codes (with no `length`).
    pub max_tokens: Option<usize>,
}

/// A motion length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Length {
    /// Motion codes (4 frames each for the released VQ-VAE).
    Codes(usize),
    /// Frames (rounded to whole codes).
    Frames(usize),
    /// Seconds (at the dataset's frame rate, rounded to whole codes).
    Seconds(f32),
}

impl std::fmt::Display for Length {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Length::Codes(n) => write!(f, "{n} codes"),
            Length::Frames(n) => write!(f, "{n} frames"),
            Length::Seconds(s) => write!(f, "{s} s"),
        }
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

/// A loaded AttT2M: tokenizer, CLIP text tower, transformer, VQ-VAE and feature statistics,
/// their weights on one device. Immutable once loaded: share it (`Arc<Model<_>>`) between
/// threads, each generating through its own [`Engine`] ([`Model::context`]); the weights are
/// uploaded once.
pub struct Model<B: Backend> {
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
    /// How the weights are stored on the device.
    dtype: WeightDType,
    /// The backend the weights were uploaded through; contexts' backends are forks of it.
    base: Mutex<B>,
}

/// A context: one generation at a time on a shared [`Model`], with its own backend (its
/// recording, KV caches and scratch). Cheap to make ([`Model::context`], [`Engine::context`]);
/// `Send`, so each thread can own one. Contexts on one model generate concurrently and give
/// what each would alone.
pub struct Engine<B: Backend> {
    model: Arc<Model<B>>,
    /// This context's backend (its device is the model's).
    pub backend: B,
}

/// The device storage of a bundle's own type: f16 where it is stored in f16, else f32.
fn stored_weight_dtype(store: &WeightStore) -> WeightDType {
    match crate::io::bundle::stored_dtype(&store.tensors) {
        Some(crate::io::weights::DType::F16) => WeightDType::F16,
        _ => WeightDType::F32,
    }
}

/// The file as `inspect` judges it (shapes, sizes the model can run, metadata, finite values,
/// usable statistics), and the parts a model needs: every component and the statistics.
fn check_bundle(store: &WeightStore) -> Result<()> {
    crate::io::validate::for_load(store, &[])?;
    let present = crate::io::bundle::detect(store);
    let missing: Vec<&str> = crate::io::schema::Component::ALL.iter().filter(|c| !present.contains(c)).map(|c| c.name()).collect();
    if !missing.is_empty() {
        return Err(Error::NotABundle {
            path: store.path.clone(),
            msg: format!("it holds no {} weights. Build a bundle with `attt2m convert --vqvae … --transformer … --clip … --mean Mean.npy --std Std.npy --out BUNDLE`", missing.join(" or ")),
        });
    }
    for key in ["mean", "std"] {
        if !store.contains(key) {
            return Err(Error::NotABundle {
                path: store.path.clone(),
                msg: format!("no `{key}` tensor (feature statistics). Build one with `attt2m convert --vqvae … --transformer … --clip … --mean Mean.npy --std Std.npy --out BUNDLE`"),
            });
        }
    }
    Ok(())
}

impl Model<GpuBackend> {
    /// Opens a bundle (`attt2m convert … --out BUNDLE` or `attt2m synth`) on the GPU.
    pub fn open(path: &Path, opts: &EngineOptions) -> Result<Arc<Self>> {
        Self::open_with(path, opts, &mut Hooks::default())
    }

    /// [`Model::open`] reporting the load to `hooks` ([`Phase::Load`]: `step` MB of the weights
    /// read of `max_steps`) and stopping with [`Error::Cancelled`] when they say so, between
    /// tensors. The open holds about one tensor beyond the device's copy of the weights.
    pub fn open_with(path: &Path, opts: &EngineOptions, hooks: &mut Hooks<'_>) -> Result<Arc<Self>> {
        if hooks.cancelled() {
            return Err(Error::Cancelled);
        }
        let t = Instant::now();
        let store = WeightStore::open(path)?;
        // A bad file is refused before the device is touched.
        check_bundle(&store)?;
        let mut runtime = opts.runtime.clone().unwrap_or_default();
        if let Some(a) = opts.adapter.as_ref().filter(|a| !a.is_empty()) {
            runtime.adapter.name = Some(a.clone());
        }
        let gpu = Arc::new(Gpu::with_options(&runtime)?);
        let model = if hooks.watching() {
            let total_mb = store.tensors.values().map(|t| t.bytes.len() as u64).sum::<u64>().div_ceil(1 << 20) as usize;
            let mut read = 0u64;
            let mut watch = |bytes: u64| {
                read += bytes;
                hooks.phase(Phase::Load, ((read >> 20) as usize).min(total_mb), total_mb, &(0..0), 0, None).is_ok()
            };
            crate::io::weights::watching_reads(&mut watch, || Self::open_on(gpu, &store, opts, t))?
        } else {
            Self::open_on(gpu, &store, opts, t)?
        };
        store.check_intact()?;
        Ok(model)
    }

    /// Opens a bundle already read on a device of the application's ([`Gpu::from_device`]).
    pub fn open_store_on(gpu: Arc<Gpu>, store: &WeightStore, opts: &EngineOptions) -> Result<Arc<Self>> {
        check_bundle(store)?;
        let model = Self::open_on(gpu, store, opts, Instant::now())?;
        store.check_intact()?;
        Ok(model)
    }

    fn open_on(gpu: Arc<Gpu>, store: &WeightStore, opts: &EngineOptions, t: Instant) -> Result<Arc<Self>> {
        let dtype = match opts.dtype {
            Dtype::F16 => WeightDType::F16,
            Dtype::F32 => WeightDType::F32,
            Dtype::FromBundle => stored_weight_dtype(store),
        };
        let tokenizer = match &opts.tokenizer {
            Some(p) => ClipTokenizer::from_file(p)?,
            None => ClipTokenizer::embedded()?,
        };
        // The kernels `attt2m tune` measured fastest on this adapter and build, else its profile's.
        let mut m = Model::load_checked(crate::backend::GpuBackend::tuned(gpu.clone(), dtype)?, store, tokenizer)?;
        m.dtype = dtype;
        gpu.wait()?;
        m.load_time = t.elapsed();
        Ok(Arc::new(m))
    }
}

impl<B: Backend> Model<B> {
    /// Builds a model on `backend` from a bundle already in memory (validated first, as
    /// `inspect` validates it).
    pub fn load(backend: B, store: &WeightStore, tokenizer: ClipTokenizer) -> Result<Self> {
        check_bundle(store)?;
        Self::load_checked(backend, store, tokenizer)
    }

    /// [`Model::load`] of a store [`check_bundle`] accepted.
    fn load_checked(mut backend: B, store: &WeightStore, tokenizer: ClipTokenizer) -> Result<Self> {
        let t = Instant::now();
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
        let dtype = stored_weight_dtype(store);
        Ok(Model { tokenizer, clip, transformer, vqvae, mean, std, metadata: store.metadata.clone(), load_time: t.elapsed(), dtype, base: Mutex::new(backend) })
    }

    /// A new context on this model (a fork of the loading backend: same device and kernels).
    pub fn context(self: &Arc<Self>) -> Engine<B> {
        let backend = self.base.lock().unwrap_or_else(|p| p.into_inner()).fork();
        Engine { model: self.clone(), backend }
    }

    /// The tokenizer (for attention-map labels and the `tokenize` command).
    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.tokenizer
    }

    /// Motion frames per code out of the decoder (4 for the released VQ-VAE).
    pub fn frames_per_code(&self) -> usize {
        self.vqvae.config().frames_per_code()
    }

    /// What the model makes: dataset, frame rate, joints, lengths, units and storage.
    pub fn info(&self) -> ModelInfo {
        // By the features' width (a width of neither dataset's, which no motion can be made
        // from, reads as HumanML3D's).
        let channels = self.mean.numel();
        let dataset = crate::io::bundle::Dataset::from_channels(channels).unwrap_or(crate::io::bundle::Dataset::T2m);
        let skeleton = crate::io::motion::skeleton::Skeleton::from_feature_dim(dataset.channels()).expect("a dataset's width");
        ModelInfo {
            dataset,
            fps: skeleton.fps,
            joints: skeleton.num_joints(),
            frames_per_code: self.frames_per_code(),
            max_codes: self.transformer.config.block_size - 1,
            units_per_meter: if skeleton.unit == "mm" { 1000.0 } else { 1.0 },
            dtype: self.dtype,
        }
    }
}

/// What a loaded model makes ([`Model::info`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelInfo {
    /// The dataset it was trained on (its features and skeleton).
    pub dataset: crate::io::bundle::Dataset,
    /// Frames per second of its motions.
    pub fps: f32,
    /// Joints of its skeleton.
    pub joints: usize,
    /// Motion frames per code.
    pub frames_per_code: usize,
    /// Most codes of one motion (one window).
    pub max_codes: usize,
    /// Position units per metre: 1 (HumanML3D, metres) or 1000 (KIT, millimetres).
    pub units_per_meter: f32,
    /// How the weights are stored on the device.
    pub dtype: WeightDType,
}

impl Engine<GpuBackend> {
    /// Opens a bundle on the GPU: [`Model::open`], then a context on it.
    pub fn open(path: &Path, opts: &EngineOptions) -> Result<Self> {
        Ok(Model::open(path, opts)?.context())
    }
}

impl<B: Backend> Engine<B> {
    /// Builds a model on `backend` from a bundle in memory, and a context on it.
    pub fn load(backend: B, store: &WeightStore, tokenizer: ClipTokenizer) -> Result<Self> {
        Ok(Arc::new(Model::load(backend, store, tokenizer)?).context())
    }

    /// The model this context generates with.
    pub fn model(&self) -> &Arc<Model<B>> {
        &self.model
    }

    /// Another context on the same model (for another thread).
    pub fn context(&self) -> Engine<B> {
        self.model.context()
    }

    /// The options and stream of sample `sample` of prompt `prompt`.
    fn sequence(&self, opts: &GenerateOptions, prompt: usize, sample: usize) -> Result<SequenceDraw> {
        let mut o = opts.sampling.clone();
        if !opts.per_prompt.is_empty() {
            let p = opts.per_prompt.get(prompt).ok_or_else(|| {
                Error::option("per_prompt", format!("options for {} prompts, but prompt {prompt} has none (give one per prompt, or none)", opts.per_prompt.len()))
            })?;
            o.seed = p.seed.unwrap_or(o.seed);
            o.greedy = p.greedy.unwrap_or(o.greedy);
            o.temperature = p.temperature.unwrap_or(o.temperature);
            o.top_k = p.top_k.unwrap_or(o.top_k);
            o.min_tokens = p.min_tokens.unwrap_or(o.min_tokens);
            o.max_tokens = p.max_tokens.or(o.max_tokens);
            if let Some(len) = p.length {
                let n = self.codes_for(len)?;
                (o.min_tokens, o.max_tokens) = (n, Some(n));
            }
        }
        if o.min_tokens == 0 {
            return Err(Error::option("min_tokens", "min tokens must be at least 1: a motion is at least one code (END first would leave nothing to decode)"));
        }
        let classes = self.model.transformer.config.classes();
        if o.top_k > classes {
            return Err(Error::option("top_k", format!("top-k {} exceeds the model's {classes} classes", o.top_k)));
        }
        Ok(SequenceDraw { options: o, stream: sample as u32 })
    }

    /// Whether a prompt's options (over `sampling`) can be generated by this model; the option at
    /// fault otherwise, as [`Engine::generate`] would refuse it (a caller batching requests of
    /// several clients checks each first, so one bad request fails alone).
    pub fn check_prompt(&self, sampling: &SampleOptions, prompt: &PromptOptions) -> Result<()> {
        let opts = GenerateOptions { sampling: sampling.clone(), per_prompt: vec![prompt.clone()], ..GenerateOptions::default() };
        let seq = self.sequence(&opts, 0, 0)?;
        crate::model::sampler::max_codes(&seq.options, self.model.transformer.config.block_size - 1)?;
        Ok(())
    }

    /// The whole codes of `len` (at least one, at most the model's cap), or the option at fault.
    pub fn codes_for(&self, len: Length) -> Result<usize> {
        let codes = self.segment_codes(len)?;
        let cap = self.model.transformer.config.block_size - 1;
        if codes > cap {
            let fpc = self.model.frames_per_code();
            return Err(Error::option("length", format!("a length of {len} is {codes} codes; the model makes 1 to {cap} ({} frames at most)", cap * fpc)));
        }
        Ok(codes)
    }

    /// Compiles every kernel a generation of `rows` rows runs (one generation of two codes per
    /// row, greedy), so the first real request does not pay for shader compilation. Returns
    /// how long it took.
    pub fn warm_up(&mut self, rows: usize) -> Result<Duration> {
        let t = Instant::now();
        let cap = self.model.transformer.config.block_size - 1;
        let sampling = SampleOptions { greedy: true, min_tokens: 2.min(cap), max_tokens: Some(2.min(cap)), ..SampleOptions::default() };
        let opts = GenerateOptions { sampling, samples: rows.max(1), ..GenerateOptions::default() };
        self.generate(&["warm up"], &opts)?;
        Ok(t.elapsed())
    }

    /// [`Engine::warm_up`] for each batch size in `rows` (kernels are chosen by row count: a
    /// batch of 6 runs other kernels than one motion). Returns the time it took in all.
    pub fn warm_up_rows(&mut self, rows: &[usize]) -> Result<Duration> {
        let mut sizes: Vec<usize> = rows.iter().map(|&r| r.max(1)).collect();
        sizes.sort_unstable();
        sizes.dedup();
        let mut total = Duration::ZERO;
        for r in sizes {
            total += self.warm_up(r)?;
        }
        Ok(total)
    }

    /// The tokenizer (for attention-map labels and the `tokenize` command).
    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.model.tokenizer
    }

    /// The motion-word cross-attention maps of a generated motion: one `[codes, 77]` map per
    /// cross-attention block, averaged over heads, with the token strings for the rows.
    pub fn attention_maps(&mut self, g: &Generated) -> Result<(Vec<Tensor>, Vec<String>)> {
        let maps = self.model.transformer.cross_attention_maps(&mut self.backend, &g.word_features, &g.codes)?;
        Ok((maps, self.model.tokenizer.token_strings(&g.tokens)))
    }

    /// Generates `opts.samples` motions for each text, in batches of
    /// [`Engine::rows_per_batch`] rows (all of them in one batch where they fit).
    pub fn generate<S: AsRef<str>>(&mut self, texts: &[S], opts: &GenerateOptions) -> Result<Generation> {
        self.generate_with(texts, opts, &mut Hooks::default())
    }

    /// [`Engine::generate`] reporting every step to `hooks` and stopping with
    /// [`Error::Cancelled`] when they say so (the engine stays usable).
    pub fn generate_with<S: AsRef<str>>(&mut self, texts: &[S], opts: &GenerateOptions, hooks: &mut Hooks<'_>) -> Result<Generation> {
        let mut all = Generation { motions: Vec::new(), times: PhaseTimes::default() };
        for rows in self.batches(texts.len(), opts)? {
            let g = self.generate_rows(texts, opts, rows, hooks)?;
            all.times.add(&g.times);
            all.motions.extend(g.motions);
        }
        Ok(all)
    }

    /// Generates request rows `rows` (row = prompt × `opts.samples` + sample) in one batch:
    /// what [`Engine::generate`] gives for those rows, for callers that write each batch's
    /// motions as it comes (see [`Engine::batches`]).
    pub fn generate_rows<S: AsRef<str>>(&mut self, texts: &[S], opts: &GenerateOptions, rows: std::ops::Range<usize>, hooks: &mut Hooks<'_>) -> Result<Generation> {
        if hooks.cancelled() {
            return Err(Error::Cancelled);
        }
        let m = self.model.clone();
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
        for (i, text) in texts[prompts.clone()].iter().enumerate() {
            crate::io::tokenizer::check_text(text.as_ref()).map_err(|why| Error::option("text", format!("prompt {}: the text {why}", prompts.start + i)))?;
            let (ids, cut) = m.tokenizer.encode(text.as_ref())?;
            if ids[1] == m.tokenizer.eot() {
                return Err(Error::option("text", format!("prompt {}: the tokenizer maps {:?} to no tokens", prompts.start + i, crate::io::tokenizer::preview(text.as_ref()))));
            }
            tokens.push(ids);
            truncated.push(cut);
        }
        times.tokenize = t.elapsed();
        hooks.phase(Phase::Tokenize, 0, 1, &rows, total, None)?;

        let t = Instant::now();
        let watching = hooks.watching();
        let mut watch = |step: usize, steps: usize| hooks.phase(Phase::Text, step, steps, &rows, total, None);
        let (word, sentence) = m.clip.embed_watched(&mut self.backend, &tokens, watching.then_some(&mut watch as _))?;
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
        let seqs: Vec<SequenceDraw> = rows.clone().map(|row| self.sequence(opts, row / samples, row % samples)).collect::<Result<_>>()?;
        let cap = m.transformer.config.block_size - 1;
        let max_steps = seqs.iter().map(|q| q.options.max_tokens.unwrap_or(cap)).max().unwrap_or(cap);
        let end_rows = hooks.end_rows.take();
        let ended = std::cell::RefCell::new(vec![false; rows.len()]);
        let is_ended = |r: usize| {
            let e = end_rows.as_ref().is_some_and(|f| f(rows.start + r));
            ended.borrow_mut()[r] |= e;
            e
        };
        let mut on_step = |step: usize, codes: &[Vec<u32>]| hooks.step(&Progress { phase: Phase::Sampling, step, max_steps, rows: rows.clone(), total_rows: total, codes, segment: None });
        let sampled = generate_window_ending(&mut self.backend, &m.transformer, &conds, &seqs, &Window::default(), &mut times.step_done, &mut on_step, &is_ended);
        hooks.end_rows = end_rows;
        let codes = sampled?;
        // Ended rows are left out: decoded, their few codes would be a motion nobody asked for.
        let ended = ended.into_inner();
        if ended.iter().all(|&e| e) {
            return Err(Error::Cancelled);
        }
        let kept: Vec<usize> = (0..rows.len()).filter(|&r| !ended[r]).collect();
        let (codes, conds): (Vec<Vec<u32>>, Vec<(Tensor, Tensor)>) = codes.into_iter().zip(conds).enumerate().filter(|(r, _)| !ended[*r]).map(|(_, p)| p).unzip();
        times.sample = t.elapsed();
        times.steps = codes.iter().map(|c| c.len()).max().unwrap_or(0) + 1;

        let t = Instant::now();
        let mut watch = |step: usize, steps: usize| hooks.phase(Phase::Decode, step, steps, &rows, total, None);
        let feats = m.vqvae.decode_batch_watched(&mut self.backend, &codes, watching.then_some(&mut watch as _))?;
        times.decode = t.elapsed();

        let t = Instant::now();
        let mut motions = Vec::with_capacity(codes.len());
        for ((row, (c, f)), (word_features, _)) in kept.into_iter().map(|r| rows.start + r).zip(codes.into_iter().zip(feats)).zip(conds) {
            let (prompt, sample) = (row / samples, row % samples);
            let raw = denormalize(&f, &m.mean, &m.std)?;
            let motion = Motion::from_features(raw)?;
            let k = prompt - prompts.start;
            motions.push(Generated { text: texts[prompt].as_ref().to_string(), prompt, sample, truncated: truncated[k], codes: c, tokens: tokens[k].clone(), word_features, motion });
        }
        times.joints = t.elapsed();
        Ok(Generation { motions, times })
    }
}
