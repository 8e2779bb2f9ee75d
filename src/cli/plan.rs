//! `attt2m plan`: the buffer plan of one forward step, printed before anything runs: every
//! dispatch with the buffers it touches, the allocations intermediates share, and the peak.

use crate::backend::Backend;
use crate::gpu::{Gpu, WeightDType};
use crate::io::bundle::Dataset;
use crate::io::schema::Component;
use crate::io::weights::WeightStore;
use crate::model::clip::ClipText;
use crate::model::transformer::{Conditioning, Transformer};
use crate::Tensor;
use std::path::PathBuf;
use std::sync::Arc;

/// Which step to plan.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// One incremental transformer step (one code per sequence).
    Step,
    /// The transformer prefill (word K/V and the sentence token).
    Prefill,
    /// The CLIP text tower.
    Clip,
}

/// Options of `attt2m plan`.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// A bundle; without it, synthetic weights of the released shapes (or `--small`).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// With synthetic weights: the small test configuration.
    #[arg(long, conflicts_with = "weights")]
    pub small: bool,
    /// The step to plan.
    #[arg(long, value_enum, default_value_t = Stage::Step)]
    pub stage: Stage,
    /// Sequences (or texts) in the batch (1 to 1024).
    #[arg(long, default_value_t = 1, value_parser = super::batch_size)]
    pub batch: usize,
    /// Store weights as f16.
    #[arg(long)]
    pub f16: bool,
    /// Print only the summary line.
    #[arg(long)]
    pub summary: bool,
    /// Adapter name substring.
    #[arg(long)]
    pub adapter: Option<String>,
}

/// Runs `attt2m plan`.
pub fn run(args: &PlanArgs) -> anyhow::Result<()> {
    let store = match &args.weights {
        Some(p) => {
            let store = WeightStore::open(p)?;
            let needs = if args.stage == Stage::Clip { Component::ClipText } else { Component::Transformer };
            crate::io::validate::for_load(&store, &[needs])?;
            store
        }
        None => {
            let (t, m) = crate::io::synth::synth_bundle(Dataset::T2m, 1, args.small);
            WeightStore::from_parts("synthetic", t, m)
        }
    };
    let gpu = Arc::new(Gpu::new(args.adapter.as_deref())?);
    let dtype = if args.f16 { WeightDType::F16 } else { WeightDType::F32 };
    let mut b = crate::backend::GpuBackend::tuned(gpu, dtype)?;
    let batch = args.batch.max(1);
    let text = match args.stage {
        Stage::Clip => {
            let clip = ClipText::load(&mut b, &store)?;
            let ctx = clip.config.context;
            let mut row = vec![0u32; ctx];
            row[0] = 49406;
            row[1] = 49407;
            let rows = vec![row; batch];
            let out = clip.record(&mut b, &rows)?;
            b.describe_plan(&[&out.word_features, &out.sentence_features])
        }
        Stage::Step | Stage::Prefill => {
            let t = Transformer::load(&mut b, &store)?;
            let cfg = t.config;
            let words = cfg.word_positions.unwrap_or(77);
            let word = b.input(&Tensor::zeros(&[batch, words, cfg.clip_dim]));
            let sentence = b.input(&Tensor::zeros(&[batch, cfg.clip_dim]));
            let mut dec = t.decoder(&mut b, batch, words)?;
            let logits = dec.prefill(&mut b, &t, &Conditioning { word: &word, sentence: &sentence }, &[], false)?;
            if args.stage == Stage::Prefill {
                b.describe_plan(&[&logits])
            } else {
                b.read(&[&logits])?;
                let logits = dec.step(&mut b, &t, &vec![0; batch])?;
                b.describe_plan(&[&logits])
            }
        }
    };
    let persistent = b.persistent_bytes;
    if args.summary {
        println!("{}", text.lines().last().unwrap_or_default());
    } else {
        print!("{text}");
    }
    println!("persistent device memory (weights and states): {} bytes ({:.1} MiB)", persistent, persistent as f64 / (1 << 20) as f64);
    Ok(())
}
