//! `attt2m generate`: text to motion files (BVH, npy, JSON, GIF), batched over prompts and samples.

use crate::engine::{Engine, EngineOptions, GenerateOptions, Length, PromptOptions};
use crate::io::motion::export;
use crate::model::sampler::SampleOptions;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// What `generate` prints when no weights are found.
pub const NO_WEIGHTS_HELP: &str = "no weights: pass --weights BUNDLE or set ATTT2M_WEIGHTS.
To build a bundle from the released AttT2M files (nothing but attt2m is needed):
  1. Download the AttT2M pretrained models (Google Drive id 1UguYU5YSmhOanzPp79AsLxTeyIjPHEZA,
     see github.com/ZcyMonkey/AttT2M) and unpack them: pretrain_models/HumanML3D/{VQVAE,Trans}/...
  2. Get CLIP ViT-B/32 weights: `model.safetensors` of huggingface.co/openai/clip-vit-base-patch32.
  3. Get HumanML3D's Mean.npy and Std.npy (T2M-GPT's evaluator bundle, checkpoints/t2m/VQVAEV3_CB1024_CMT_H1024_NRES3/meta/{mean,std}.npy).
  4. attt2m convert --vqvae pretrain_models/HumanML3D/VQVAE/net_last.pth \\
       --transformer pretrain_models/HumanML3D/Trans/net_best_fid.pth \\
       --clip model.safetensors --mean mean.npy --std std.npy --dataset t2m \\
       --out attt2m-humanml3d.safetensors
To try the pipeline without them: attt2m synth --dataset t2m --seed 1 --out synth.safetensors (the motion is noise).";

/// Options of `attt2m generate`.
#[derive(clap::Args, Debug)]
pub struct GenerateArgs {
    /// Bundle written by `attt2m convert` (default: `$ATTT2M_WEIGHTS`).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// A prompt (repeatable).
    #[arg(long)]
    pub text: Vec<String>,
    /// A file with one prompt per line (blank lines skipped).
    #[arg(long)]
    pub prompts: Option<PathBuf>,
    /// A segment of one long motion, `TEXT#SECONDS` (`TEXT#`: END decides), repeatable, in
    /// order: each segment is sampled under its own text after the codes before it.
    #[arg(long, value_name = "TEXT#SECONDS", conflicts_with_all = ["text", "prompts"])]
    pub compose: Vec<String>,
    /// The segments of one long motion from a file, one `TEXT#SECONDS` a line (blank lines and
    /// lines starting with `//` skipped); after any --compose.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["text", "prompts"])]
    pub compose_file: Option<PathBuf>,
    /// Continue this clip of dataset features (T, 263 or 251) `.npy`, as `joints --features`
    /// takes: it is normalised with the bundle's statistics and encoded, and its codes start
    /// the motion. With --text, each prompt continues it (END decides the length).
    #[arg(long, value_name = "CLIP.npy")]
    pub continue_from: Option<PathBuf>,
    /// Codes kept as context when a long motion's window slides or its text changes.
    #[arg(long, default_value_t = crate::model::compose::DEFAULT_KEEP, value_parser = super::keep, allow_hyphen_values = true)]
    pub keep: usize,
    /// Also write each long motion's segments (.json): text, codes, frames and seconds of each.
    #[arg(long, value_name = "FILE.json")]
    pub segments_out: Option<PathBuf>,
    /// Output file(s); the format follows the extension: .bvh, .npy (joints), .json, .gif.
    /// With several motions, `walk.bvh` becomes `walk-p0-s0.bvh`, `walk-p0-s1.bvh`, … (prompt, sample).
    #[arg(long, required = true)]
    pub out: Vec<PathBuf>,
    /// Also write the de-normalized 263/251-d features (.npy).
    #[arg(long)]
    pub features_out: Option<PathBuf>,
    /// Also write the motion-word cross-attention maps (.png): rows text tokens, columns codes,
    /// one panel per cross-attention block.
    #[arg(long)]
    pub attention_png: Option<PathBuf>,
    /// Also write the code ids (.json).
    #[arg(long)]
    pub codes_out: Option<PathBuf>,
    /// Samples per prompt (1 to 1024).
    #[arg(long, default_value_t = 1, value_parser = super::batch_size)]
    pub samples: usize,
    /// Motions (prompt × sample) per device batch, 1 to 1024 (default: as many as the device's
    /// free memory allows, at most 64). The files do not depend on it.
    #[arg(long, value_parser = super::batch_size)]
    pub batch_size: Option<usize>,
    /// Seed of the multinomial draws (the same seed gives the same files).
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    pub seed: u64,
    /// Argmax instead of sampling.
    #[arg(long)]
    pub greedy: bool,
    /// Softmax temperature (multinomial only).
    #[arg(long, default_value_t = 1.0, conflicts_with = "greedy")]
    pub temperature: f32,
    /// Keep only the k most likely codes (0 = all, as the official sampler; multinomial only).
    #[arg(long, default_value_t = 0, conflicts_with = "greedy")]
    pub top_k: usize,
    /// END is masked until this many codes exist (the official code crashes on an early END).
    #[arg(long, default_value_t = 1)]
    pub min_tokens: usize,
    /// At most this many codes (50 = the official cap, 200 frames).
    #[arg(long)]
    pub max_tokens: Option<usize>,
    /// An exact length in seconds for every prompt (END masked before it, forced at it; rounded
    /// to whole codes at the dataset's frame rate).
    #[arg(long, conflicts_with_all = ["codes", "min_tokens", "max_tokens", "compose", "compose_file", "continue_from"])]
    pub seconds: Option<f32>,
    /// An exact length in codes for every prompt (4 frames each for the released VQ-VAE).
    #[arg(long, conflicts_with_all = ["min_tokens", "max_tokens", "compose", "compose_file", "continue_from"])]
    pub codes: Option<usize>,
    /// Store weights as f16 on the device: `--dtype f16`.
    #[arg(long)]
    pub f16: bool,
    /// How weights are stored on the device: f16 or f32 (default: as the bundle stores them).
    #[arg(long, value_name = "f16|f32", conflicts_with = "f16")]
    pub dtype: Option<super::DeviceDtype>,

    /// Adapter name substring.
    #[arg(long)]
    pub adapter: Option<String>,
    /// A HuggingFace tokenizer.json instead of the embedded CLIP tokenizer.
    #[arg(long)]
    pub tokenizer: Option<PathBuf>,
    /// No progress bars or summary.
    #[arg(long)]
    pub quiet: bool,
}

/// Reads the prompts of `--text` and `--prompts`.
pub fn prompts(args: &GenerateArgs) -> anyhow::Result<Vec<String>> {
    let mut v = args.text.clone();
    for t in &v {
        if let Err(why) = crate::io::tokenizer::check_text(t) {
            bail!("--text {:?} {why}", crate::io::tokenizer::preview(t));
        }
    }
    if let Some(p) = &args.prompts {
        let lines = crate::io::text_lines(p).context("cannot read the --prompts file")?;
        if lines.is_empty() {
            bail!("{}: the prompts file has no prompts (one per line)", p.display());
        }
        for (n, line) in &lines {
            if let Err(why) = crate::io::tokenizer::check_text(line) {
                bail!("{}:{n}: the prompt {why}", p.display());
            }
        }
        v.extend(lines.into_iter().map(|(_, l)| l));
    }
    if v.is_empty() {
        bail!("no prompt: give --text \"...\" or --prompts FILE");
    }
    Ok(v)
}

/// The path of motion `(prompt, sample)` for output `base` when `many` motions are written.
pub fn numbered(base: &Path, many: bool, prompt: usize, sample: usize) -> PathBuf {
    if !many {
        return base.to_path_buf();
    }
    let stem = base.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = base.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    base.with_file_name(format!("{stem}-p{prompt}-s{sample}{ext}"))
}

/// The most motions one `generate` run writes (each output's names are checked before any work).
pub const MAX_MOTIONS: usize = 1_000_000;

/// Checks every output of `generate` against its inputs and each other, and their formats: for
/// `motions` prompts (or scripts) of `--samples` each, every numbered name it will write.
pub(crate) fn check_outputs(args: &GenerateArgs, motions: usize) -> anyhow::Result<()> {
    let total = motions.saturating_mul(args.samples);
    if total > MAX_MOTIONS {
        bail!("{motions} prompt(s) x --samples {} = {total} motions; one run writes at most {MAX_MOTIONS} (split the prompts file)", args.samples);
    }
    let many = total > 1;
    let names = |base: &Path| -> Vec<PathBuf> {
        if !many {
            return vec![base.to_path_buf()];
        }
        (0..motions).flat_map(|p| (0..args.samples).map(move |s| (p, s))).map(|(p, s)| numbered(base, true, p, s)).collect()
    };
    let mut outputs: Vec<super::paths::OutputSet> = args.out.iter().map(|o| ("--out", names(o))).collect();
    for (flag, p) in [("--attention-png", &args.attention_png), ("--features-out", &args.features_out)] {
        if let Some(p) = p {
            outputs.push((flag, names(p)));
        }
    }
    for (flag, p) in [("--codes-out", &args.codes_out), ("--segments-out", &args.segments_out)] {
        if let Some(p) = p {
            outputs.push((flag, vec![p.clone()]));
        }
    }
    let weights = weights_or_env(&args.weights);
    let inputs = super::paths::given(&[
        ("--weights", weights.as_deref()),
        ("--prompts", args.prompts.as_deref()),
        ("--tokenizer", args.tokenizer.as_deref()),
        ("--compose-file", args.compose_file.as_deref()),
        ("--continue-from", args.continue_from.as_deref()),
    ]);
    super::paths::check_output_set(&inputs, &outputs)?;
    for o in &args.out {
        crate::io::motion::check_format(o, "--out")?;
    }
    // Side outputs have one format each.
    for (flag, p, ext) in [("--features-out", &args.features_out, "npy"), ("--codes-out", &args.codes_out, "json"), ("--attention-png", &args.attention_png, "png"), ("--segments-out", &args.segments_out, "json")] {
        if let Some(p) = p.as_deref().filter(|p| !p.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext))) {
            bail!("{}: {flag} writes a `.{ext}` file; give it a `.{ext}` name", p.display());
        }
    }
    Ok(())
}

/// `--weights`, else `$ATTT2M_WEIGHTS`; None when neither is given.
pub(crate) fn weights_or_env(arg: &Option<PathBuf>) -> Option<PathBuf> {
    arg.clone().or_else(|| std::env::var_os("ATTT2M_WEIGHTS").map(PathBuf::from))
}

/// [`weights_or_env`], or an error saying how to get weights.
pub(crate) fn weights_path(arg: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    weights_or_env(arg).ok_or_else(|| anyhow::anyhow!(NO_WEIGHTS_HELP))
}

/// Opens the engine on `--weights` (or `$ATTT2M_WEIGHTS`) with a spinner.
pub(crate) fn open_engine(args: &GenerateArgs) -> anyhow::Result<Engine<crate::backend::GpuBackend>> {
    let weights = weights_path(&args.weights)?;
    if !weights.exists() {
        bail!("{}: no such file.\n{NO_WEIGHTS_HELP}", weights.display());
    }
    let pb = spinner(args.quiet, &format!("loading {}", weights.display()));
    let opts = EngineOptions { adapter: args.adapter.clone(), dtype: super::dtype_flag(args.dtype, args.f16), tokenizer: args.tokenizer.clone(), runtime: Some(crate::gpu::RuntimeOptions::from_env()?) };
    let engine = Engine::open(&weights, &opts)?;
    pb.finish_and_clear();
    Ok(engine)
}

/// The sampling flags.
pub(crate) fn sampling(args: &GenerateArgs) -> SampleOptions {
    SampleOptions { greedy: args.greedy, seed: args.seed, temperature: args.temperature, top_k: args.top_k, min_tokens: args.min_tokens, max_tokens: args.max_tokens }
}

/// A progress bar over the request's motions (hidden for one batch, where the spinner shows).
fn progress(hidden: bool, rows: u64) -> ProgressBar {
    if hidden {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(rows);
    pb.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} motions {elapsed} (eta {eta})").unwrap());
    pb
}

pub(crate) fn spinner(quiet: bool, msg: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new_spinner();
    pb.set_style(ProgressStyle::with_template("{spinner} {msg} {elapsed}").unwrap());
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(Duration::from_millis(120));
    pb
}

/// Runs `attt2m generate`.
pub fn run(args: &GenerateArgs) -> anyhow::Result<()> {
    if super::compose::is_long(args) {
        return super::compose::run(args);
    }
    if args.segments_out.is_some() {
        bail!("--segments-out describes a long motion's segments: give --compose, --compose-file or --continue-from");
    }
    if args.keep != crate::model::compose::DEFAULT_KEEP {
        bail!("--keep {} sets the context of a long motion's window slides: give --compose, --compose-file or --continue-from (a single prompt never slides)", args.keep);
    }
    let texts = prompts(args)?;
    check_outputs(args, texts.len())?;
    let mut engine = open_engine(args)?;
    let sampling = sampling(args);
    let length = args.seconds.map(Length::Seconds).or(args.codes.map(Length::Codes));
    let per_prompt = match length {
        Some(length) => vec![PromptOptions { length: Some(length), ..PromptOptions::default() }; texts.len()],
        None => Vec::new(),
    };
    let opts = GenerateOptions { sampling, samples: args.samples, batch_size: args.batch_size, per_prompt };
    let batches = engine.batches(texts.len(), &opts)?;
    let rows = batches.last().map_or(0, |b| b.end);
    let many = rows > 1;
    let pb = progress(args.quiet || batches.len() == 1, rows as u64);
    let mut times = crate::engine::PhaseTimes::default();
    let mut summary = Vec::with_capacity(rows.min(1 << 16));
    let mut all_codes: Vec<Vec<u32>> = Vec::new();
    let one = spinner(args.quiet || batches.len() > 1, &format!("generating {rows} motion(s)"));
    // All outputs or none: every file goes to a temporary as its batch finishes (so memory
    // holds one batch), and all are renamed into place once every batch has been written.
    crate::io::staged(|| {
        for range in &batches {
            let gen = engine.generate_rows(&texts, &opts, range.clone(), &mut crate::engine::Hooks::default())?;
            times.add(&gen.times);
            for g in gen.motions.iter().filter(|g| g.truncated && g.sample == 0) {
                pb.suspend(|| note!("warning: prompt {} was longer than CLIP's 77 tokens and was truncated", g.prompt));
            }
            for g in &gen.motions {
                for o in &args.out {
                    export(&g.motion, &numbered(o, many, g.prompt, g.sample), &g.text)?;
                }
                if let Some(a) = &args.attention_png {
                    let (maps, tokens) = engine.attention_maps(g)?;
                    crate::io::attention_map::write_png(&numbered(a, many, g.prompt, g.sample), &maps, &tokens, &g.text)?;
                }
                if let Some(f) = &args.features_out {
                    let feats = g.motion.features.as_ref().expect("generated motions carry features");
                    crate::io::npy::write_npy_f32(numbered(f, many, g.prompt, g.sample), feats)?;
                }
                summary.push((g.prompt, g.sample, g.codes.len(), g.motion.num_frames()));
                if args.codes_out.is_some() {
                    all_codes.push(g.codes.clone());
                }
            }
            pb.inc(range.len() as u64);
        }
        if let Some(c) = &args.codes_out {
            let json = if many { serde_json::to_string(&all_codes)? } else { serde_json::to_string(&all_codes[0])? };
            crate::io::write_atomic(c, json.as_bytes())?;
        }
        anyhow::Ok(())
    })?;
    pb.finish_and_clear();
    one.finish_and_clear();
    if !args.quiet {
        let t = &times;
        let per = t.sample.as_secs_f64() * 1e3 / t.steps.max(1) as f64;
        note!(
            "{} motion(s) in {} batch(es) on {}: load {:.2}s, tokenize {:.1}ms, CLIP {:.1}ms, sampling {:.2}s ({} steps, {:.1} ms/step), decode {:.1}ms, joints {:.1}ms",
            rows,
            batches.len(),
            engine.backend.gpu.info.name,
            engine.model().load_time.as_secs_f64(),
            t.tokenize.as_secs_f64() * 1e3,
            t.clip.as_secs_f64() * 1e3,
            t.sample.as_secs_f64(),
            t.steps,
            per,
            t.decode.as_secs_f64() * 1e3,
            t.joints.as_secs_f64() * 1e3
        );
        for (prompt, sample, codes, frames) in summary.iter().take(20) {
            note!("  prompt {prompt} sample {sample}: {codes} codes, {frames} frames");
        }
        if summary.len() > 20 {
            note!("  … and {} more", summary.len() - 20);
        }
    }
    Ok(())
}
