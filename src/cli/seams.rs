//! `attt2m seams`: composes motions from a script and compares joint speed and acceleration
//! around text switches and window slides with the same statistics inside segments
//! ([`crate::eval::seams`]). The method is the same on synthetic and real weights.

use crate::engine::{ComposeOptions, Engine, EngineOptions, Prefix, DEFAULT_DECODE_CHUNK};
use crate::eval::seams::{measure, Kinematics, SeamInput, CLEARANCE};
use crate::model::sampler::SampleOptions;
use anyhow::bail;
use std::path::PathBuf;

/// Options of `attt2m seams`.
#[derive(clap::Args, Debug)]
pub struct SeamsArgs {
    /// Bundle written by `attt2m convert` (default: `$ATTT2M_WEIGHTS`).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// A segment, `TEXT#SECONDS` (repeatable, in order).
    #[arg(long, value_name = "TEXT#SECONDS")]
    pub compose: Vec<String>,
    /// Segments from a file, one `TEXT#SECONDS` a line.
    #[arg(long, value_name = "FILE")]
    pub compose_file: Option<PathBuf>,
    /// Motions to compose and measure (streams 0..N of the seed).
    #[arg(long, default_value_t = 8, value_parser = super::batch_size)]
    pub samples: usize,
    /// Seed of the draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Softmax temperature.
    #[arg(long, default_value_t = 1.0)]
    pub temperature: f32,
    /// Keep only the k most likely codes (0 = all).
    #[arg(long, default_value_t = 0)]
    pub top_k: usize,
    /// Codes kept as context when the window slides or the text changes.
    #[arg(long, default_value_t = crate::model::compose::DEFAULT_KEEP, value_parser = super::keep, allow_hyphen_values = true)]
    pub keep: usize,
    /// Also write the report as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub json: Option<PathBuf>,
    /// Store weights as f16 on the device: `--dtype f16`.
    #[arg(long)]
    pub f16: bool,
    /// How weights are stored on the device: f16 or f32 (default: as the bundle stores them).
    #[arg(long, value_name = "f16|f32", conflicts_with = "f16")]
    pub dtype: Option<super::DeviceDtype>,

    /// Adapter name substring.
    #[arg(long)]
    pub adapter: Option<String>,
}

fn row(name: &str, k: &Kinematics) -> String {
    format!(
        "{name:<14} {:>5} {:>7} {:>8.3} {:>8.3} {:>8.3} {:>9.2} {:>9.2} {:>9.2} {:>11} {:>9}",
        k.seams,
        k.speed.n,
        k.speed.mean,
        k.speed.p95,
        k.speed.max,
        k.accel.mean,
        k.accel.p95,
        k.accel.max,
        percent(k.speed_above_inside_p95),
        percent(k.accel_above_inside_p95)
    )
}

/// A share as a percentage, or `n/a` where there is nothing to compare.
fn percent(share: Option<f64>) -> String {
    share.map_or_else(|| "n/a".into(), |s| format!("{:.1}%", 100.0 * s))
}

/// Runs `attt2m seams`.
pub fn run(args: &SeamsArgs) -> anyhow::Result<()> {
    let script = super::compose::script(&args.compose, args.compose_file.as_deref())?;
    if script.is_empty() {
        bail!("no segments: give --compose TEXT#SECONDS (repeatable) or --compose-file FILE");
    }
    let weights = super::generate::weights_path(&args.weights)?;
    let inputs = super::paths::given(&[("--weights", Some(weights.as_path())), ("--compose-file", args.compose_file.as_deref())]);
    super::paths::check_outputs(&inputs, &super::paths::given(&[("--json", args.json.as_deref())]))?;
    if let Some(j) = &args.json {
        super::paths::check_ext("--json", j, "json")?;
    }
    let mut engine = Engine::open(&weights, &EngineOptions { adapter: args.adapter.clone(), dtype: super::dtype_flag(args.dtype, args.f16), tokenizer: None, runtime: Some(crate::gpu::RuntimeOptions::from_env()?) })?;
    let sampling = SampleOptions { seed: args.seed, temperature: args.temperature, top_k: args.top_k, ..SampleOptions::default() };
    let opts = ComposeOptions { sampling, samples: args.samples, keep: args.keep, prefix: Prefix::None, decode_chunk: DEFAULT_DECODE_CHUNK, batch_size: None };
    let comp = engine.compose(&script, &opts)?;
    let fpc = engine.model().frames_per_code();
    let marks: Vec<(Vec<usize>, Vec<usize>)> = comp.motions.iter().map(|c| (c.boundaries(), c.slides(fpc))).collect();
    let inputs: Vec<SeamInput> = comp.motions.iter().zip(&marks).map(|(c, (sw, sl))| SeamInput { joints: &c.motion.joints, fps: c.motion.fps, switches: sw, slides: sl }).collect();
    let report = measure(&inputs)?;
    println!(
        "{} motion(s) of {} segments ({} frames each on average), keep {}: {} text switches, {} window slides",
        comp.motions.len(),
        script.len(),
        comp.motions.iter().map(|c| c.motion.num_frames()).sum::<usize>() / comp.motions.len().max(1),
        args.keep,
        report.switches.seams,
        report.slides.seams
    );
    println!("{:<14} {:>5} {:>7} {:>26} {:>29} {:>20}", "", "seams", "samples", "speed m/s mean/p95/max", "accel m/s² mean/p95/max", "> inside p95 (v, a)");
    println!("{}", row("inside", &report.inside));
    println!("{}", row("text switches", &report.switches));
    println!("{}", row("window slides", &report.slides));
    if report.inside.speed.n == 0 {
        println!("no frame lies {CLEARANCE} or more frames from every seam: segments too short for an inside to compare with (n/a)");
    }
    if let Some(p) = &args.json {
        crate::io::write_atomic(p, serde_json::to_string_pretty(&report)?.as_bytes())?;
    }
    Ok(())
}
