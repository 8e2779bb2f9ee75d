//! `attt2m synth`: seeded synthetic weights of the released (or a small) configuration.

use crate::io::bundle::Dataset;
use crate::io::convert::{cast_floats_f16, keeps_f32, FloatDType};
use crate::io::schema;
use crate::io::synth::synth_bundle;
use crate::io::weights::{write_safetensors, WeightStore};
use std::path::PathBuf;

/// Write a seeded synthetic bundle (CLIP text + VQ-VAE + transformer + mean/std) generated from
/// the weights schema. Full size is ~1.3 GB in f32; --small gives a few MB.
#[derive(clap::Args, Debug, Clone)]
pub struct SynthArgs {
    /// Dataset layout (t2m: 263 features, kit: 251).
    #[arg(long, default_value = "t2m")]
    pub dataset: Dataset,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Small config (VQ width 64, transformer embed 64, CLIP width 64) instead of the released one.
    #[arg(long)]
    pub small: bool,
    /// Float storage: f32 or f16 (codebook and mean/std stay f32). A bundle's only: an
    /// evaluator is written in f32.
    #[arg(long, default_value = "f32", conflicts_with = "evaluator")]
    pub dtype: FloatDType,
    /// Write a T2M evaluator (text and motion encoders, for `attt2m eval`) of the released
    /// sizes (or, with --small, those of the test fixture) instead of a bundle.
    #[arg(long)]
    pub evaluator: bool,
    /// Output safetensors file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Generates, validates and writes the bundle.
pub fn run(args: &SynthArgs) -> anyhow::Result<()> {
    super::paths::check_outputs(&[], &[("--out", &args.out)])?;
    super::paths::check_ext("--out", &args.out, "safetensors")?;
    if args.evaluator {
        use crate::io::evaluator::{synthetic_evaluator, EvaluatorSizes};
        let c = args.dataset.channels();
        let sizes = if args.small { EvaluatorSizes::small(c) } else { EvaluatorSizes::released(c) };
        let store = synthetic_evaluator(sizes, args.seed);
        write_safetensors(&args.out, &store.tensors, &store.metadata)?;
        println!("wrote {} (T2M evaluator, {} tensors, {:.1} MB, synthetic, seed {})", args.out.display(), store.tensors.len(), store.nbytes() as f64 / 1e6, args.seed);
        return Ok(());
    }
    let (mut tensors, mut meta) = synth_bundle(args.dataset, args.seed, args.small);
    if args.dtype == FloatDType::F16 {
        cast_floats_f16(&mut tensors, keeps_f32);
    }
    meta.insert("dtype".into(), if args.dtype == FloatDType::F16 { "f16" } else { "f32" }.into());
    let store = WeightStore::from_parts(&args.out, tensors, meta);
    schema::validate_all(&store)?;
    write_safetensors(&args.out, &store.tensors, &store.metadata)?;
    println!(
        "wrote {} ({} tensors, {:.1} MB, synthetic, seed {})",
        args.out.display(),
        store.tensors.len(),
        store.nbytes() as f64 / 1e6,
        args.seed
    );
    Ok(())
}
