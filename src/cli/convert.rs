//! `attt2m convert`: official checkpoints to one validated safetensors file.

use crate::io::bundle::Dataset;
use crate::io::convert::{convert, ConvertOptions, FloatDType};
use std::path::PathBuf;

/// Convert official weights (`.pth` or safetensors) into one safetensors file: one component
/// under its official names, or a bundle when several inputs (or --mean/--std) are given.
#[derive(clap::Args, Debug, Clone)]
pub struct ConvertArgs {
    /// VQ-VAE checkpoint (`net_last.pth`, dict key `net`) or safetensors.
    #[arg(long)]
    pub vqvae: Option<PathBuf>,
    /// Transformer checkpoint (`net_best_fid.pth`, dict key `trans`) or safetensors.
    #[arg(long)]
    pub transformer: Option<PathBuf>,
    /// CLIP text tower: safetensors (OpenAI or HuggingFace names) or a state_dict `.pth`/`.bin`.
    #[arg(long)]
    pub clip: Option<PathBuf>,
    /// Feature mean (`Mean.npy`); needs --std.
    #[arg(long)]
    pub mean: Option<PathBuf>,
    /// Feature std (`Std.npy`); needs --mean.
    #[arg(long)]
    pub std: Option<PathBuf>,
    /// Dataset (t2m or kit); must agree with the VQ-VAE and the statistics when given.
    #[arg(long)]
    pub dataset: Option<Dataset>,
    /// Float storage: keep (each tensor as the input stores it), f32, or f16 (codebook and
    /// mean/std stay f32).
    #[arg(long, default_value = "keep")]
    pub dtype: FloatDType,
    /// Transformer attention heads (not visible in shapes; default: input metadata, else 16).
    #[arg(long, requires = "transformer")]
    pub n_head: Option<usize>,
    /// CLIP text-tower heads (default: input metadata, else 8).
    #[arg(long, requires = "clip")]
    pub transformer_heads: Option<usize>,
    /// VQ-VAE dilation growth rate (default: input metadata, else 3).
    #[arg(long, requires = "vqvae")]
    pub dilation_growth_rate: Option<usize>,
    /// Output safetensors file (written atomically, only after validation).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `convert` and prints a summary.
pub fn run(args: &ConvertArgs) -> anyhow::Result<()> {
    let inputs = super::paths::given(&[
        ("--vqvae", args.vqvae.as_deref()),
        ("--transformer", args.transformer.as_deref()),
        ("--clip", args.clip.as_deref()),
        ("--mean", args.mean.as_deref()),
        ("--std", args.std.as_deref()),
    ]);
    super::paths::check_outputs(&inputs, &[("--out", &args.out)])?;
    super::paths::check_ext("--out", &args.out, "safetensors")?;
    let opts = ConvertOptions {
        vqvae: args.vqvae.clone(),
        transformer: args.transformer.clone(),
        clip: args.clip.clone(),
        mean: args.mean.clone(),
        std: args.std.clone(),
        dataset: args.dataset,
        dtype: args.dtype,
        n_head: args.n_head,
        transformer_heads: args.transformer_heads,
        dilation_growth_rate: args.dilation_growth_rate,
        out: args.out.clone(),
    };
    let r = convert(&opts)?;
    let comps: Vec<_> = r.configs.keys().map(|c| c.name()).collect();
    println!(
        "wrote {} ({}: {}), {} tensors, {:.1} MB",
        r.out.display(),
        if r.bundle { "bundle" } else { "single component" },
        comps.join(", "),
        r.tensors,
        r.bytes as f64 / 1e6
    );
    Ok(())
}
