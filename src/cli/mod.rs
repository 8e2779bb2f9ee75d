//! The command line: one small module per command; `main.rs` only parses and dispatches.

pub mod clip;
pub mod compose;
pub mod convert;
pub mod eval;
pub mod generate;
pub mod inspect;
pub mod log;
pub mod joints;
pub mod paths;
pub mod plan;
pub mod sample;
pub mod seams;
pub mod selftest;
#[cfg(feature = "serve")]
pub mod serve;
pub mod signals;
pub mod synth;
pub mod tune;
pub mod vq;

use clap::{Parser, Subcommand};

/// attt2m: AttT2M text-to-motion on WGSL compute kernels.
#[derive(Parser, Debug)]
#[command(name = "attt2m", version, about, long_about = None)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Every command.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run every operator on this adapter against the scalar reference at the model's sizes.
    Selftest(selftest::SelftestArgs),
    /// Kernel throughput on this adapter; with --e2e, text to motion on synthetic released-shape weights.
    Bench(selftest::BenchArgs),
    /// Time each operator class's kernel variants on this adapter and cache the fastest for it.
    Tune(tune::TuneArgs),
    /// Text to motion files (.bvh, .npy, .json, .gif), batched over prompts and samples.
    Generate(generate::GenerateArgs),
    /// CLIP token ids of texts (77 per text, as clip.tokenize(truncate=True)).
    Tokenize(clip::TokenizeArgs),
    /// CLIP word and sentence features of texts, to a safetensors file.
    EmbedText(clip::EmbedTextArgs),
    /// Sample motion codes from CLIP features with the global-local transformer.
    Sample(sample::SampleArgs),
    /// Motion features to VQ-VAE code ids (body-part encoder + quantizer).
    Encode(vq::EncodeArgs),
    /// Code ids to motion features (codebook + temporal-conv decoder).
    Decode(vq::DecodeArgs),
    /// Encode then decode, and print the reconstruction error.
    Reconstruct(vq::ReconstructArgs),
    /// Convert official checkpoints (.pth) and CLIP weights into engine safetensors (or a bundle).
    Convert(convert::ConvertArgs),
    /// Describe a weights file: components, configuration, sizes, schema verdict.
    Inspect(inspect::InspectArgs),
    /// Write seeded synthetic weights of the released (or small) shapes. The motion they give is noise.
    Synth(synth::SynthArgs),
    /// Joint positions (and BVH / JSON / GIF / npy exports) from 263/251-d features.
    Joints(joints::JointsArgs),
    /// Table 1 of the paper on a test split: R-precision, FID, MM-Dist, Diversity (and
    /// MultiModality) of generated motions (or, with --vq, VQ-VAE reconstructions) and of the real ones.
    Eval(eval::EvalArgs),
    /// The T2M evaluator's text and motion embeddings of given inputs (the official `get_co_embeddings`).
    EvalEmbed(eval::EvalEmbedArgs),
    /// The official metrics (FID, R-precision, MM-Dist, Diversity) of given embeddings.
    Metrics(eval::MetricsArgs),
    /// Seams of long motions: joint speed and acceleration around text switches and window
    /// slides of composed motions, against the same inside segments.
    Seams(seams::SeamsArgs),
    /// Print the buffer plan of one forward step (dispatches, shared allocations, peak memory).
    Plan(plan::PlanArgs),
    /// List the adapters wgpu can see.
    Adapters,
    /// Serve the model over HTTP: a JSON API (batched, streamed progress, metrics) and a page
    /// that plays the motion in 3D.
    #[cfg(feature = "serve")]
    Serve(serve::ServeArgs),
}

/// Parses a count argument in `lo..=hi` (clap value parser): sizes from the command line are
/// bounded before anything is allocated from them.
pub(crate) fn count_in(s: &str, lo: usize, hi: usize) -> Result<usize, String> {
    let v: usize = s.trim().parse().map_err(|_| format!("`{s}` is not a whole number"))?;
    if v < lo || v > hi {
        return Err(format!("{v} is outside {lo}..={hi}"));
    }
    Ok(v)
}

/// A batch size: 1 to 1024 sequences.
pub(crate) fn batch_size(s: &str) -> Result<usize, String> {
    count_in(s, 1, 1024)
}

/// Codes kept when a long motion's window slides: 0 to 1000 (the model's window bounds it further).
pub(crate) fn keep(s: &str) -> Result<usize, String> {
    count_in(s, 0, 1000)
}

/// A repetition count: 1 to 100000.
pub(crate) fn repetitions(s: &str) -> Result<usize, String> {
    count_in(s, 1, 100_000)
}

/// `--dtype` of the commands that open a model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceDtype {
    F16,
    F32,
}

/// The storage `--dtype` (or its alias `--f16`) asks for; neither: as the bundle stores it.
fn dtype_flag(dtype: Option<DeviceDtype>, f16: bool) -> crate::engine::Dtype {
    match (dtype, f16) {
        (Some(DeviceDtype::F32), _) => crate::engine::Dtype::F32,
        (Some(DeviceDtype::F16), _) | (None, true) => crate::engine::Dtype::F16,
        (None, false) => crate::engine::Dtype::FromBundle,
    }
}

/// The flag of each library option (the library's messages name its own options).
const FLAGS: [(&str, &str); 9] = [
    ("temperature", "--temperature"),
    ("max_tokens", "--max-tokens"),
    ("min_tokens", "--min-tokens"),
    ("top_k", "--top-k"),
    ("greedy", "--greedy"),
    ("keep", "--keep"),
    ("samples", "--samples"),
    ("batch_size", "--batch-size"),
    // generate's exact length (a long motion's segments say `--compose` themselves).
    ("length", "--seconds / --codes"),
];

/// A library error as the command line says it: a bad option led by its flag, running out of
/// device memory with the flags that help.
fn with_flags(e: anyhow::Error) -> anyhow::Error {
    if e.chain().count() > 1 {
        return e;
    }
    match e.downcast_ref::<crate::Error>() {
        Some(crate::Error::BadOption { option, .. }) => match FLAGS.iter().find(|(o, _)| o == option) {
            Some((_, flag)) => e.context(*flag),
            None => e,
        },
        Some(crate::Error::OutOfMemory { .. }) => e.context("give fewer rows at once (generate --batch-size) or --dtype f16"),
        _ => e,
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let done = run_command(cli).map_err(with_flags);
    // A report printed from a file cut short under us (inspect, plan) is no result either.
    match crate::io::mapping::faulted_files() {
        Some(e) if done.is_ok() => Err(e.into()),
        _ => done,
    }
}

fn run_command(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Selftest(a) => selftest::run_selftest(&a),
        Command::Bench(a) => selftest::run_bench(&a),
        Command::Tune(a) => tune::run(&a),
        Command::Generate(a) => generate::run(&a),
        #[cfg(feature = "serve")]
        Command::Serve(a) => serve::run(&a),
        Command::Tokenize(a) => clip::run_tokenize(&a),
        Command::EmbedText(a) => clip::run_embed_text(&a),
        Command::Sample(a) => sample::run(&a),
        Command::Encode(a) => vq::run_encode(&a),
        Command::Decode(a) => vq::run_decode(&a),
        Command::Reconstruct(a) => vq::run_reconstruct(&a),
        Command::Convert(a) => convert::run(&a),
        Command::Inspect(a) => inspect::run(&a),
        Command::Synth(a) => synth::run(&a),
        Command::Joints(a) => joints::run(&a),
        Command::Eval(a) => eval::run_eval(&a),
        Command::EvalEmbed(a) => eval::run_eval_embed(&a),
        Command::Metrics(a) => eval::run_metrics(&a),
        Command::Seams(a) => seams::run(&a),
        Command::Plan(a) => plan::run(&a),
        Command::Adapters => {
            let list = crate::gpu::list_adapters(crate::gpu::RuntimeOptions::from_env()?.backends);
            if list.is_empty() {
                anyhow::bail!(crate::Error::NoAdapter(String::new()));
            }
            for a in list {
                println!("{} ({:?}, {:?}, driver {} {})", a.name, a.backend, a.device_type, a.driver, a.driver_info);
            }
            Ok(())
        }
    }
}
