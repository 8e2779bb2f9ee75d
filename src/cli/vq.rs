//! `attt2m encode | decode | reconstruct`: motion features ↔ VQ code ids with the body-part
//! VQ-VAE. Inputs are checked before anything runs; outputs are written atomically, so a failed
//! command leaves no output file.

use crate::backend::{Backend, CpuBackend};
use crate::gpu::{Gpu, WeightDType};
use crate::io::finite::check_stats_file;
use crate::io::motion::{denormalize, normalize};
use crate::io::npy::{read_npy_f32, read_npy_ids_shaped, write_npy_f32};
use crate::io::schema::Component;
use crate::io::weights::WeightStore;
use crate::model::vqvae::VqVae;
use crate::Tensor;
use anyhow::{anyhow, bail, Context};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where the model runs.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct DeviceArgs {
    /// Run on the scalar CPU reference instead of the GPU.
    #[arg(long)]
    pub cpu: bool,
    /// GPU adapter whose name contains NAME (default: the best one; env ATTT2M_ADAPTER).
    #[arg(long, value_name = "NAME")]
    pub adapter: Option<String>,
    /// Store the GPU weights as f16 (the codebook stays f32).
    #[arg(long)]
    pub f16: bool,
}

/// Feature statistics: given together, they (de)normalise.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct StatsArgs {
    /// Per-channel mean (C,) `.npy`; with --std the input is raw features and is normalised.
    #[arg(long, value_name = "M.npy")]
    pub mean: Option<PathBuf>,
    /// Per-channel std (C,) `.npy`.
    #[arg(long, value_name = "S.npy")]
    pub std: Option<PathBuf>,
}

impl StatsArgs {
    /// The statistics files given, with their flags.
    pub fn named(&self) -> Vec<super::paths::Named<'_>> {
        super::paths::given(&[("--mean", self.mean.as_deref()), ("--std", self.std.as_deref())])
    }
}

/// `attt2m encode`: motion features to code ids.
#[derive(clap::Args, Debug, Clone)]
#[command(group(clap::ArgGroup::new("model").required(true).args(["vqvae", "weights"])))]
#[command(group(clap::ArgGroup::new("input").required(true).args(["motion", "features"])))]
pub struct EncodeArgs {
    /// VQ-VAE weights (safetensors, official `vqvae.*` names).
    #[arg(long, value_name = "FILE")]
    pub vqvae: Option<PathBuf>,
    /// A bundle (`attt2m convert … --out BUNDLE`): its VQ-VAE, and its statistics for --features.
    #[arg(long, value_name = "BUNDLE")]
    pub weights: Option<PathBuf>,
    /// Motion features, (T, C) or (1, T, C) f32 `.npy` (normalised unless --mean/--std).
    #[arg(long, value_name = "IN.npy")]
    pub motion: Option<PathBuf>,
    /// Dataset features, (T, C) f32 `.npy`, de-normalised (as `joints --features` and
    /// `generate --continue-from` take): normalised with the bundle's statistics (or
    /// --mean/--std). The codes are those `generate --continue-from` starts with.
    #[arg(long, value_name = "CLIP.npy", conflicts_with = "motion")]
    pub features: Option<PathBuf>,
    /// Output: a JSON array of code ids.
    #[arg(long, value_name = "CODES.json")]
    pub out: PathBuf,
    #[command(flatten)]
    pub stats: StatsArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// `attt2m decode`: code ids to motion features.
#[derive(clap::Args, Debug, Clone)]
pub struct DecodeArgs {
    /// VQ-VAE weights (safetensors).
    #[arg(long, value_name = "FILE")]
    pub vqvae: PathBuf,
    /// Code ids: a JSON array, or an int32/int64 `.npy`.
    #[arg(long, value_name = "CODES.json|.npy")]
    pub codes: PathBuf,
    /// Output features (4L, C) f32 `.npy` (de-normalised when --mean/--std are given).
    #[arg(long, value_name = "OUT.npy")]
    pub out: PathBuf,
    #[command(flatten)]
    pub stats: StatsArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// `attt2m reconstruct`: encode then decode, and report the error against the input.
#[derive(clap::Args, Debug, Clone)]
pub struct ReconstructArgs {
    /// VQ-VAE weights (safetensors).
    #[arg(long, value_name = "FILE")]
    pub vqvae: PathBuf,
    /// Motion features, (T, C) or (1, T, C) f32 `.npy`.
    #[arg(long, value_name = "IN.npy")]
    pub motion: PathBuf,
    /// Optional output of the reconstructed features (same space as the input).
    #[arg(long, value_name = "OUT.npy")]
    pub out: Option<PathBuf>,
    /// Optional output of the codes (JSON array).
    #[arg(long, value_name = "CODES.json")]
    pub codes_out: Option<PathBuf>,
    #[command(flatten)]
    pub stats: StatsArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// What `reconstruct` measured.
#[derive(Clone, Debug)]
pub struct ReconstructReport {
    /// The codes of the input.
    pub codes: Vec<u32>,
    /// Input frames.
    pub frames_in: usize,
    /// Reconstructed frames (4 per code).
    pub frames_out: usize,
    /// Mean squared error over the compared frames, in the input's feature space.
    pub mse: f64,
    /// Largest absolute difference.
    pub max_abs: f32,
    /// The reconstruction, in the input's feature space.
    pub motion: Tensor,
}

fn load_stats(s: &StatsArgs) -> anyhow::Result<Option<(Tensor, Tensor)>> {
    match (&s.mean, &s.std) {
        (None, None) => Ok(None),
        (Some(m), Some(sd)) => {
            let (mean, std) = (read_npy_f32(m)?, read_npy_f32(sd)?);
            check_stats_file(m, &mean.data, &mean.shape, false)?;
            check_stats_file(sd, &std.data, &std.shape, true)?;
            Ok(Some((mean, std)))
        }
        _ => bail!("--mean and --std go together: give both or neither"),
    }
}

fn load_motion(path: &Path, stats: &Option<(Tensor, Tensor)>) -> anyhow::Result<Tensor> {
    let m = read_npy_f32(path)?;
    let shape = match m.shape.as_slice() {
        [t, c] | [1, t, c] => vec![*t, *c],
        s => bail!("{}: expected motion of shape (T, C) or (1, T, C), got {s:?}", path.display()),
    };
    let m = m.reshape(&shape)?;
    check_finite(path, &m)?;
    Ok(match stats {
        Some((mean, std)) => normalize(&m, mean, std).with_context(|| format!("normalising {}", path.display()))?,
        None => m,
    })
}

/// A bundle's `mean` and `std` (for raw `--features`), checked as `inspect` checks them.
fn bundle_stats(path: &Path, flag: &str) -> anyhow::Result<(Tensor, Tensor)> {
    let store = WeightStore::open(path)?;
    if !store.contains("mean") || !store.contains("std") {
        bail!("{}: {flag} holds no `mean`/`std` statistics, so --features (dataset features) cannot be normalised: give a bundle, --mean M.npy --std S.npy, or normalised --motion", path.display());
    }
    crate::io::validate::for_load(&store, &[Component::Vqvae])?;
    let c = store.shape("mean").map(|s| s.iter().product()).unwrap_or(0);
    Ok((store.f32_shaped("mean", &[c])?, store.f32_shaped("std", &[c])?))
}

/// Fails at the first NaN or infinity of a (T, C) array, naming the file, frame and channel.
pub(crate) fn check_finite(path: &Path, m: &Tensor) -> anyhow::Result<()> {
    if let Some(i) = m.data.iter().position(|v| !v.is_finite()) {
        let c = m.shape[1].max(1);
        bail!("{}: non-finite value {} at frame {}, channel {}", path.display(), m.data[i], i / c, i % c);
    }
    Ok(())
}

/// Reads code ids from a JSON array (or a one-row nested array) or an integer `.npy`.
pub fn read_codes(path: &Path) -> anyhow::Result<Vec<u32>> {
    let raw: Vec<i64> = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy")) {
        // One sequence: (N,) or (1, N); a batch of sequences is not one motion.
        let (shape, ids) = read_npy_ids_shaped(path)?;
        if !(shape.len() == 1 || (shape.len() == 2 && shape[0] == 1)) {
            bail!("{}: codes of shape {shape:?}; expected one sequence, (N,) or (1, N)", path.display());
        }
        ids
    } else {
        let text = crate::io::read_text(path)?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
        let arr = match &v {
            serde_json::Value::Array(a) if a.len() == 1 && a[0].is_array() => a[0].as_array().unwrap(),
            serde_json::Value::Array(a) => a,
            _ => bail!("{}: expected a JSON array of code ids", path.display()),
        };
        arr.iter()
            .enumerate()
            .map(|(i, x)| x.as_i64().ok_or_else(|| anyhow!("{}: entry {i} ({x}) is not an integer code id", path.display())))
            .collect::<anyhow::Result<_>>()?
    };
    if raw.is_empty() {
        bail!("{}: empty: no codes (a motion needs at least one)", path.display());
    }
    raw.iter()
        .enumerate()
        .map(|(i, &c)| u32::try_from(c).map_err(|_| anyhow!("{}: code {c} at position {i} is not a valid id", path.display())))
        .collect()
}

fn write_codes(path: &Path, codes: &[u32]) -> anyhow::Result<()> {
    let mut bytes = serde_json::to_vec(codes)?;
    bytes.push(b'\n');
    crate::io::write_atomic(path, &bytes)?;
    Ok(())
}

/// A model-level job run on whichever backend the device arguments pick.
trait Job {
    type Out;
    fn run<B: Backend>(self, b: &mut B, store: &WeightStore) -> anyhow::Result<Self::Out>;
}

fn dispatch<J: Job>(dev: &DeviceArgs, weights: &Path, job: J) -> anyhow::Result<J::Out> {
    let store = WeightStore::open(weights)?;
    crate::io::validate::for_load(&store, &[Component::Vqvae])?;
    if dev.cpu {
        job.run(&mut CpuBackend::new(), &store)
    } else {
        let gpu = Arc::new(Gpu::new(dev.adapter.as_deref())?);
        let dtype = if dev.f16 { WeightDType::F16 } else { WeightDType::F32 };
        job.run(&mut crate::backend::GpuBackend::tuned(gpu, dtype)?, &store)
    }
}

// Each job names its input file in errors from the model: the weights have loaded by then, so
// what the model refuses is that input (channels, frames, code ids).
struct Encode<'a>(Tensor, &'a Path);
impl Job for Encode<'_> {
    type Out = Vec<u32>;
    fn run<B: Backend>(self, b: &mut B, store: &WeightStore) -> anyhow::Result<Vec<u32>> {
        let vq = VqVae::load(b, store)?;
        // In windows where one pass would not fit (the result is the one-pass codes).
        vq.encode_long(b, &self.0, crate::engine::DEFAULT_DECODE_CHUNK).with_context(|| self.1.display().to_string())
    }
}

struct Decode<'a>(Vec<u32>, &'a Path);
impl Job for Decode<'_> {
    type Out = Tensor;
    fn run<B: Backend>(self, b: &mut B, store: &WeightStore) -> anyhow::Result<Tensor> {
        let vq = VqVae::load(b, store)?;
        vq.decode_long(b, &self.0, crate::engine::DEFAULT_DECODE_CHUNK).with_context(|| self.1.display().to_string())
    }
}

struct Reconstruct<'a>(Tensor, &'a Path);
impl Job for Reconstruct<'_> {
    type Out = crate::model::vqvae::Reconstruction;
    fn run<B: Backend>(self, b: &mut B, store: &WeightStore) -> anyhow::Result<Self::Out> {
        let vq = VqVae::load(b, store)?;
        vq.reconstruct_long(b, &self.0, crate::engine::DEFAULT_DECODE_CHUNK).with_context(|| self.1.display().to_string())
    }
}

/// `attt2m encode`: writes the code ids of the motion as a JSON array.
pub fn run_encode(args: &EncodeArgs) -> anyhow::Result<()> {
    let mut inputs = super::paths::given(&[
        ("--vqvae", args.vqvae.as_deref()),
        ("--weights", args.weights.as_deref()),
        ("--motion", args.motion.as_deref()),
        ("--features", args.features.as_deref()),
    ]);
    inputs.extend(args.stats.named());
    super::paths::check_outputs(&inputs, &[("--out", &args.out)])?;
    super::paths::check_ext("--out", &args.out, "json")?;
    let (model, flag) = match (&args.vqvae, &args.weights) {
        (Some(v), _) => (v, "--vqvae"),
        (None, Some(w)) => (w, "--weights"),
        (None, None) => bail!("give the model: --vqvae FILE or --weights BUNDLE"),
    };
    let mut stats = load_stats(&args.stats)?;
    let input = match (&args.motion, &args.features) {
        (Some(m), _) => m,
        (None, Some(f)) => {
            if stats.is_none() {
                stats = Some(bundle_stats(model, flag)?);
            }
            f
        }
        (None, None) => bail!("give the input: --motion IN.npy (normalised) or --features CLIP.npy (dataset features)"),
    };
    let motion = load_motion(input, &stats)?;
    let codes = dispatch(&args.device, model, Encode(motion, input))?;
    write_codes(&args.out, &codes)?;
    note!("{} codes -> {}", codes.len(), args.out.display());
    Ok(())
}

/// `attt2m decode`: writes the decoded features (4L, C).
pub fn run_decode(args: &DecodeArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("--vqvae", args.vqvae.as_path()), ("--codes", args.codes.as_path())];
    inputs.extend(args.stats.named());
    super::paths::check_outputs(&inputs, &[("--out", &args.out)])?;
    super::paths::check_ext("--out", &args.out, "npy")?;
    let stats = load_stats(&args.stats)?;
    let codes = read_codes(&args.codes)?;
    let out = dispatch(&args.device, &args.vqvae, Decode(codes, &args.codes))?;
    let out = match &stats {
        Some((mean, std)) => denormalize(&out, mean, std)?,
        None => out,
    };
    write_npy_f32(&args.out, &out)?;
    note!("{} frames -> {}", out.shape[0], args.out.display());
    Ok(())
}

/// Encodes and decodes the motion and measures the error over the frames both have, in the
/// input's feature space (raw when --mean/--std are given, else normalised).
pub fn reconstruct(args: &ReconstructArgs) -> anyhow::Result<ReconstructReport> {
    let stats = load_stats(&args.stats)?;
    let raw = load_motion(&args.motion, &None)?;
    let motion = match &stats {
        Some((mean, std)) => normalize(&raw, mean, std)?,
        None => raw.clone(),
    };
    let rec = dispatch(&args.device, &args.vqvae, Reconstruct(motion, &args.motion))?;
    let out = match &stats {
        Some((mean, std)) => denormalize(&rec.motion, mean, std)?,
        None => rec.motion,
    };
    let (t_in, t_out, c) = (raw.shape[0], out.shape[0], raw.shape[1]);
    let n = t_in.min(t_out) * c;
    let (mut se, mut max_abs) = (0f64, 0f32);
    for (a, b) in raw.data[..n].iter().zip(&out.data[..n]) {
        let d = a - b;
        se += (d as f64) * (d as f64);
        max_abs = max_abs.max(d.abs());
    }
    Ok(ReconstructReport { codes: rec.codes, frames_in: t_in, frames_out: t_out, mse: se / n as f64, max_abs, motion: out })
}

/// `attt2m reconstruct`: prints the reconstruction error and writes the optional outputs.
pub fn run_reconstruct(args: &ReconstructArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("--vqvae", args.vqvae.as_path()), ("--motion", args.motion.as_path())];
    inputs.extend(args.stats.named());
    let outputs = super::paths::given(&[("--out", args.out.as_deref()), ("--codes-out", args.codes_out.as_deref())]);
    super::paths::check_outputs(&inputs, &outputs)?;
    for (flag, p, ext) in [("--out", &args.out, "npy"), ("--codes-out", &args.codes_out, "json")] {
        if let Some(p) = p {
            super::paths::check_ext(flag, p, ext)?;
        }
    }
    let r = reconstruct(args)?;
    crate::io::staged(|| {
        if let Some(p) = &args.codes_out {
            write_codes(p, &r.codes)?;
        }
        if let Some(p) = &args.out {
            write_npy_f32(p, &r.motion)?;
        }
        anyhow::Ok(())
    })?;
    let space = if args.stats.mean.is_some() { "raw features" } else { "normalised features" };
    println!(
        "{} frames -> {} codes -> {} frames; over the first {} frames ({space}): MSE {:.6e}, max abs {:.6e}",
        r.frames_in,
        r.codes.len(),
        r.frames_out,
        r.frames_in.min(r.frames_out),
        r.mse,
        r.max_abs
    );
    Ok(())
}
