//! `attt2m sample`: CLIP features → motion code ids with the global-local transformer.

use crate::backend::{Backend, CpuBackend, GpuBackend};
use crate::gpu::{Gpu, WeightDType};
use crate::io::npy::read_npy_f32;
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
    #[arg(long)]
    pub word_features: PathBuf,
    /// CLIP sentence feature, f32 `.npy` of shape (512,) or (1, 512).
    #[arg(long)]
    pub sentence_feature: PathBuf,
    /// Greedy argmax decoding.
    #[arg(long, conflicts_with = "seed", required_unless_present = "seed")]
    pub greedy: bool,
    /// Seed of multinomial sampling (the official sampler).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Softmax temperature (multinomial only).
    #[arg(long, conflicts_with = "greedy", default_value_t = 1.0)]
    pub temperature: f32,
    /// Keep only the K most likely classes (multinomial only; 0 = all).
    #[arg(long, conflicts_with = "greedy", default_value_t = 0)]
    pub top_k: usize,
    /// Draw N samples in one batch; the output becomes an array of arrays.
    #[arg(long)]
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
    let store = WeightStore::open(&args.transformer)?;
    let (word, sentence) = conditioning(args)?;
    let ids = if args.cpu {
        sample_on(&mut CpuBackend::new(), &store, args, word, sentence)?
    } else {
        let gpu = std::sync::Arc::new(Gpu::new(args.adapter.as_deref())?);
        let dtype = if args.f16 { WeightDType::F16 } else { WeightDType::F32 };
        sample_on(&mut GpuBackend::new(gpu, dtype), &store, args, word, sentence)?
    };
    let json = if args.samples.is_some() { serde_json::to_string(&ids)? } else { serde_json::to_string(&ids[0])? };
    write_atomic(&args.out, format!("{json}\n").as_bytes())?;
    Ok(())
}

/// The CLIP features of the one text. Extension point: `--clip/--text` will compute them here
/// with the CLIP text tower instead of reading `.npy` files.
fn conditioning(args: &SampleArgs) -> anyhow::Result<(Tensor, Tensor)> {
    let word = read_npy_f32(&args.word_features)?;
    let sentence = read_npy_f32(&args.sentence_feature)?;
    let word = match word.shape.as_slice() {
        &[w, c] => word.reshape(&[w, c])?,
        &[1, w, c] => word.reshape(&[w, c])?,
        s => bail!("{}: word features must have shape (77, 512) or (1, 77, 512), got {s:?}", args.word_features.display()),
    };
    let sentence = match sentence.shape.as_slice() {
        &[c] | &[1, c] => sentence.reshape(&[c])?,
        s => bail!("{}: sentence feature must have shape (512,) or (1, 512), got {s:?}", args.sentence_feature.display()),
    };
    for (path, t) in [(&args.word_features, &word), (&args.sentence_feature, &sentence)] {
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
    let (wf, sf) = (&args.word_features, &args.sentence_feature);
    t.check_features(&word, &sentence).with_context(|| format!("features {} / {}", wf.display(), sf.display()))?;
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
