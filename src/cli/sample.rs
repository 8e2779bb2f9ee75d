//! `attt2m sample`: CLIP features → motion code ids with the global-local transformer.

use crate::backend::{Backend, CpuBackend};
use crate::gpu::{Gpu, WeightDType};
use crate::io::npy::read_npy_f32;
use crate::io::schema::Component;
use crate::io::weights::WeightStore;
use crate::io::write_atomic;
use crate::model::sampler::{generate, SampleOptions};
use crate::model::transformer::Transformer;
use crate::Tensor;
use anyhow::{bail, Context};
use std::path::PathBuf;

/// Arguments of `attt2m sample`.
#[derive(clap::Args, Debug, Clone)]
pub struct SampleArgs {
    /// Transformer weights (safetensors, official key names).
    #[arg(long)]
    pub transformer: PathBuf,
    /// CLIP word features, f32 `.npy` of shape (77, 512) or (1, 77, 512).
    #[arg(long, required_unless_present = "text", requires = "sentence_feature", conflicts_with = "text")]
    pub word_features: Option<PathBuf>,
    /// CLIP sentence feature, f32 `.npy` of shape (512,) or (1, 512).
    #[arg(long, requires = "word_features")]
    pub sentence_feature: Option<PathBuf>,
    /// CLIP text weights (or a bundle holding them): compute the features of `--text` instead.
    #[arg(long, requires = "text")]
    pub clip: Option<PathBuf>,
    /// The text to condition on (with `--clip`).
    #[arg(long, requires = "clip")]
    pub text: Option<String>,
    /// A HuggingFace tokenizer.json instead of the embedded CLIP tokenizer (with `--text`).
    #[arg(long)]
    pub tokenizer: Option<PathBuf>,
    /// Greedy argmax decoding.
    #[arg(long, conflicts_with = "seed", required_unless_present = "seed")]
    pub greedy: bool,
    /// Seed of multinomial sampling (the official sampler).
    #[arg(long, allow_hyphen_values = true)]
    pub seed: Option<u64>,
    /// Softmax temperature (multinomial only).
    #[arg(long, conflicts_with = "greedy", default_value_t = 1.0)]
    pub temperature: f32,
    /// Keep only the K most likely classes (multinomial only; 0 = all).
    #[arg(long, conflicts_with = "greedy", default_value_t = 0)]
    pub top_k: usize,
    /// Draw N samples in one batch (1 to 1024); the output becomes an array of arrays.
    #[arg(long, value_parser = super::batch_size)]
    pub samples: Option<usize>,
    /// END is masked until this many codes exist.
    #[arg(long, default_value_t = 1)]
    pub min_tokens: usize,
    /// At most this many codes (capped at block_size - 1 = 50).
    #[arg(long)]
    pub max_tokens: Option<usize>,
    /// VQ-VAE weights whose codebook size must equal the transformer's code count.
    #[arg(long)]
    pub vqvae: Option<PathBuf>,
    /// Run the scalar CPU reference instead of the GPU.
    #[arg(long)]
    pub cpu: bool,
    /// Store GPU matrices as f16.
    #[arg(long, conflicts_with = "cpu")]
    pub f16: bool,
    /// GPU adapter name (substring, case-insensitive).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Output JSON file of ids.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `attt2m sample`.
pub fn run(args: &SampleArgs) -> anyhow::Result<()> {
    let inputs = super::paths::given(&[
        ("--transformer", Some(args.transformer.as_path())),
        ("--word-features", args.word_features.as_deref()),
        ("--sentence-feature", args.sentence_feature.as_deref()),
        ("--clip", args.clip.as_deref()),
        ("--tokenizer", args.tokenizer.as_deref()),
        ("--vqvae", args.vqvae.as_deref()),
    ]);
    super::paths::check_outputs(&inputs, &[("--out", &args.out)])?;
    super::paths::check_ext("--out", &args.out, "json")?;
    let store = WeightStore::open(&args.transformer)?;
    crate::io::validate::for_load(&store, &[Component::Transformer])?;
    let ids = if args.cpu {
        let mut b = CpuBackend::new();
        let (word, sentence) = conditioning(&mut b, args)?;
        sample_on(&mut b, &store, args, word, sentence)?
    } else {
        let gpu = std::sync::Arc::new(Gpu::new(args.adapter.as_deref())?);
        let dtype = if args.f16 { WeightDType::F16 } else { WeightDType::F32 };
        let mut b = crate::backend::GpuBackend::tuned(gpu, dtype)?;
        let (word, sentence) = conditioning(&mut b, args)?;
        sample_on(&mut b, &store, args, word, sentence)?
    };
    let json = if args.samples.is_some() { serde_json::to_string(&ids)? } else { serde_json::to_string(&ids[0])? };
    write_atomic(&args.out, format!("{json}\n").as_bytes())?;
    Ok(())
}

/// The CLIP features of the one text: computed by the CLIP text tower from `--clip/--text`, or
/// read from the `.npy` files.
fn conditioning<B: Backend>(b: &mut B, args: &SampleArgs) -> anyhow::Result<(Tensor, Tensor)> {
    if let (Some(clip), Some(text)) = (&args.clip, &args.text) {
        let tok = match &args.tokenizer {
            Some(p) => crate::io::tokenizer::ClipTokenizer::from_file(p)?,
            None => crate::io::tokenizer::ClipTokenizer::embedded()?,
        };
        let (ids, truncated) = tok.encode(text)?;
        if truncated {
            note!("warning: --text is longer than CLIP's 77 tokens and was truncated");
        }
        let store = WeightStore::open(clip)?;
        crate::io::validate::for_load(&store, &[Component::ClipText])?;
        let model = crate::model::clip::ClipText::load(b, &store).with_context(|| format!("loading {}", clip.display()))?;
        let (word, sentence) = model.embed(b, &[ids])?;
        let (ctx, w) = (word.shape[1], word.shape[2]);
        let e = sentence.shape[1];
        return Ok((word.reshape(&[ctx, w])?, sentence.reshape(&[e])?));
    }
    let (Some(wf), Some(sf)) = (&args.word_features, &args.sentence_feature) else {
        bail!("give --word-features W.npy --sentence-feature S.npy, or --clip FILE --text \"...\"");
    };
    let word = read_npy_f32(wf)?;
    let sentence = read_npy_f32(sf)?;
    let word = match word.shape.as_slice() {
        &[w, c] => word.reshape(&[w, c])?,
        &[1, w, c] => word.reshape(&[w, c])?,
        s => bail!("{}: word features must have shape (77, 512) or (1, 77, 512), got {s:?}", wf.display()),
    };
    let sentence = match sentence.shape.as_slice() {
        &[c] | &[1, c] => sentence.reshape(&[c])?,
        s => bail!("{}: sentence feature must have shape (512,) or (1, 512), got {s:?}", sf.display()),
    };
    for (path, t) in [(wf, &word), (sf, &sentence)] {
        if let Some(i) = t.data.iter().position(|v| !v.is_finite()) {
            bail!("{}: non-finite value {} at element {i}", path.display(), t.data[i]);
        }
    }
    Ok((word, sentence))
}

fn sample_on<B: Backend>(b: &mut B, store: &WeightStore, args: &SampleArgs, word: Tensor, sentence: Tensor) -> anyhow::Result<Vec<Vec<u32>>> {
    let t = Transformer::load(b, store).with_context(|| format!("loading {}", args.transformer.display()))?;
    if let Some(path) = &args.vqvae {
        check_codebook(path, t.config.num_vq)?;
    }
    let n = args.samples.unwrap_or(1);
    if n == 0 {
        bail!("--samples must be at least 1");
    }
    if args.top_k > t.config.classes() {
        bail!("--top-k {} exceeds the {} classes", args.top_k, t.config.classes());
    }
    let source = match (&args.word_features, &args.sentence_feature) {
        (Some(wf), Some(sf)) => format!("features {} / {}", wf.display(), sf.display()),
        _ => "CLIP features of --text".to_string(),
    };
    t.check_features(&word, &sentence).with_context(|| source.clone())?;
    let opts = SampleOptions {
        greedy: args.greedy,
        seed: args.seed.unwrap_or(0),
        temperature: args.temperature,
        top_k: args.top_k,
        min_tokens: args.min_tokens,
        max_tokens: args.max_tokens,
    };
    let conds = vec![(word, sentence); n];
    Ok(generate(b, &t, &conds, &opts)?)
}

/// Checks that the VQ-VAE's codebook has `num_vq` codes.
fn check_codebook(path: &std::path::Path, num_vq: usize) -> anyhow::Result<()> {
    let vq = WeightStore::open(path)?;
    let name = ["vqvae.quantizer.codebook", "quantizer.codebook"]
        .into_iter()
        .find(|n| vq.contains(n))
        .with_context(|| format!("{}: no `vqvae.quantizer.codebook` tensor", path.display()))?;
    let codes = vq.shape(name).map(|s| s[0]).unwrap_or(0);
    if codes != num_vq {
        bail!("{}: the VQ-VAE codebook has {codes} codes but the transformer predicts {num_vq}; they are not a pair", path.display());
    }
    Ok(())
}
