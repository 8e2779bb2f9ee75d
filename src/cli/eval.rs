//! `attt2m eval` (Table 1 of the paper on a test split), `attt2m eval-embed` (the official
//! evaluator wrapper's `get_co_embeddings` on given inputs) and `attt2m metrics` (the official
//! metric functions on given embeddings).

use crate::backend::{Backend, CpuBackend};
use crate::engine::{Engine, EngineOptions};
use crate::eval::dataset::{SplitRules, TestSplit};
use crate::eval::metrics;
use crate::eval::protocol::{self, EvalOptions, Mode, Report, RowSummary, Stat, BATCH, TOP_K};
use crate::eval::words::WordVectorizer;
use crate::gpu::{Gpu, WeightDType};
use crate::io::evaluator::load_evaluator;
use crate::io::glove::Glove;
use crate::io::npy::{read_npy_f32, read_npy_f64};
use crate::io::weights::{write_safetensors, StoredTensor, WeightStore};
use crate::model::evaluator::{CoInputs, Evaluator};
use crate::Rng;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The GloVe files' prefix in T2M's `glove/` directory.
pub const GLOVE_PREFIX: &str = "our_vab";

/// A repetition count for `eval`: 1 to 1000.
fn repeats(s: &str) -> Result<usize, String> {
    super::count_in(s, 1, 1000)
}

/// Options of `attt2m eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Bundle written by `attt2m convert` (default: `$ATTT2M_WEIGHTS`).
    #[arg(long, value_name = "BUNDLE")]
    pub weights: Option<PathBuf>,
    /// The test split in HumanML3D / KIT-ML layout: test.txt, new_joint_vecs/, texts/.
    #[arg(long, value_name = "DIR")]
    pub dataset: PathBuf,
    /// The T2M evaluator: `checkpoints/t2m/text_mot_match/model/finest.tar` (or a safetensors
    /// file of it).
    #[arg(long, value_name = "FINEST")]
    pub evaluator: PathBuf,
    /// T2M's GloVe directory: our_vab_data.npy, our_vab_words.pkl, our_vab_idx.pkl.
    #[arg(long, value_name = "DIR")]
    pub glove: PathBuf,
    /// Statistics that normalize the real motions (default: the bundle's mean/std, which the
    /// official evaluation also uses: `checkpoints/t2m/VQVAEV3_CB1024_CMT_H1024_NRES3/meta`,
    /// KIT `checkpoints/kit/Comp_v6_KLD005/meta`); with --std.
    #[arg(long, value_name = "MEAN.npy", requires = "std")]
    pub mean: Option<PathBuf>,
    /// See --mean.
    #[arg(long, value_name = "STD.npy", requires = "mean")]
    pub std: Option<PathBuf>,
    /// Repetitions (the paper: 20), 1 to 1000.
    #[arg(long, default_value_t = 20, value_parser = repeats)]
    pub repeats: usize,
    /// Seed of every random choice (the same seed gives the same numbers).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Score only the first N batches of 32 texts of each repetition (a quick check, not Table 1).
    #[arg(long, value_name = "N", value_parser = super::batch_size)]
    pub batches: Option<usize>,
    /// Also compute MultiModality (30 generations per text, 10 pairs: 30x the generation time;
    /// the released evaluation has it disabled).
    #[arg(long, conflicts_with = "vq")]
    pub mm: bool,
    /// Score the VQ-VAE's reconstructions of the real motions instead of generated ones
    /// (`VQ_eval.py`).
    #[arg(long)]
    pub vq: bool,
    /// Print the report as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON report to this file.
    #[arg(long, value_name = "REPORT.json")]
    pub out: Option<PathBuf>,
    /// Store the model's weights as f16 on the device (the evaluator stays f32): `--dtype f16`.
    #[arg(long)]
    pub f16: bool,
    /// How weights are stored on the device: f16 or f32 (default: as the bundle stores them).
    #[arg(long, value_name = "f16|f32", conflicts_with = "f16")]
    pub dtype: Option<super::DeviceDtype>,

    /// Adapter name substring.
    #[arg(long)]
    pub adapter: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Options of `attt2m eval-embed`.
#[derive(clap::Args, Debug)]
pub struct EvalEmbedArgs {
    /// The T2M evaluator (finest.tar or a safetensors file of it).
    #[arg(long, value_name = "FINEST")]
    pub evaluator: PathBuf,
    /// Inputs (safetensors): word_embs (B, 22, 300), pos_ohot (B, 22, 15), cap_lens (B) int32
    /// (descending), motions (B, 196, C) normalized, m_lens (B) int32.
    #[arg(long, value_name = "IO.safetensors")]
    pub inputs: PathBuf,
    /// Output (safetensors): text_embedding and motion_embedding (B, D).
    #[arg(long, value_name = "OUT.safetensors")]
    pub out: PathBuf,
    /// Run on the scalar CPU reference instead of the GPU.
    #[arg(long)]
    pub cpu: bool,
    /// Adapter name substring.
    #[arg(long)]
    pub adapter: Option<String>,
}

/// Options of `attt2m metrics`.
#[derive(clap::Args, Debug)]
pub struct MetricsArgs {
    /// Text embeddings (N × D `.npy`, float32 or float64; N a multiple of 32, batches of 32 in order).
    #[arg(long, value_name = "T.npy", requires = "motion")]
    pub text: Option<PathBuf>,
    /// Motion embeddings matching --text row by row.
    #[arg(long, value_name = "M.npy", requires = "text")]
    pub motion: Option<PathBuf>,
    /// Reference activations (N1 × D) for FID.
    #[arg(long, value_name = "A.npy", requires = "generated")]
    pub reference: Option<PathBuf>,
    /// Generated activations (N2 × D) for FID and Diversity.
    #[arg(long, value_name = "B.npy", requires = "reference")]
    pub generated: Option<PathBuf>,
    /// Diversity index pairs: a JSON `[[first…], [second…]]` instead of a seeded draw.
    #[arg(long, value_name = "PAIRS.json")]
    pub diversity_pairs: Option<PathBuf>,
    /// Seed of the Diversity draw.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

fn load_evaluator_on<B: Backend>(b: &mut B, path: &Path) -> anyhow::Result<Evaluator<B>> {
    let store = load_evaluator(path)?;
    Evaluator::load(b, &store).with_context(|| format!("{}: loading the evaluator", path.display()))
}

/// Runs `attt2m eval`.
pub fn run_eval(args: &EvalArgs) -> anyhow::Result<()> {
    let weights = super::generate::weights_path(&args.weights)?;
    let inputs = super::paths::given(&[("--weights", Some(&weights)), ("--evaluator", Some(&args.evaluator)), ("--mean", args.mean.as_deref()), ("--std", args.std.as_deref())]);
    let outputs = super::paths::given(&[("--out", args.out.as_deref())]);
    super::paths::check_outputs(&inputs, &outputs)?;
    super::paths::check_outside(&[("--dataset", &args.dataset), ("--glove", &args.glove)], &outputs)?;
    if let Some(o) = &args.out {
        super::paths::check_ext("--out", o, "json")?;
    }
    // The inputs that do not need a device first: a bad file fails before any upload.
    let glove = Glove::read(&args.glove, GLOVE_PREFIX)?;
    let words = WordVectorizer::new(glove);
    let stats = match (&args.mean, &args.std) {
        (Some(m), Some(s)) => Some((read_npy_f32(m)?, read_npy_f32(s)?)),
        _ => None,
    };
    let mut engine = Engine::open(&weights, &EngineOptions { adapter: args.adapter.clone(), dtype: super::dtype_flag(args.dtype, args.f16), tokenizer: None, runtime: Some(crate::gpu::RuntimeOptions::from_env()?) })?;
    // The evaluator is scored in f32, whatever the model's storage.
    let model_dtype = engine.backend.dtype;
    engine.backend.dtype = WeightDType::F32;
    let evaluator = load_evaluator_on(&mut engine.backend, &args.evaluator);
    engine.backend.dtype = model_dtype;
    let evaluator = evaluator?;
    // The evaluator and the model must score the same features before the dataset is blamed.
    let model_channels = engine.stats().0.numel();
    if evaluator.config.channels != model_channels {
        let name = |c: usize| crate::io::bundle::Dataset::from_channels(c).map_or(format!("{c}-d features"), |d| format!("{d}, {c}-d features"));
        anyhow::bail!("{}: the --evaluator scores {}, but the --weights model makes {}: give the evaluator of the model's dataset", args.evaluator.display(), name(evaluator.config.channels), name(model_channels));
    }
    let rules = SplitRules::for_channels(evaluator.config.channels).with_context(|| format!("{}: the evaluator", args.evaluator.display()))?;
    let split = TestSplit::read(&args.dataset, rules)?;
    let (mean, std) = match &stats {
        Some((m, s)) => (m.data.clone(), s.data.clone()),
        None => (engine.stats().0.data.clone(), engine.stats().1.data.clone()),
    };
    let whole = split.items.len() / BATCH;
    if let Some(b) = args.batches.filter(|&b| whole > 0 && (b > whole || b == 0)) {
        anyhow::bail!("--batches {b}: the test split of {} has {} motions, {whole} batch(es) of {BATCH}; give 1 to {whole}, or leave it out for all", args.dataset.display(), split.items.len());
    }
    let batches = args.batches.unwrap_or(whole);
    let mode = if args.vq { Mode::VqReconstruction } else { Mode::Generated };
    if !args.quiet {
        note!(
            "{} on {}: {} test motions from {} ids ({} skipped by the official rules), {} texts per repetition ({batches} batches of {BATCH}), {} repetition(s), seed {}",
            if args.vq { "VQ-VAE reconstructions" } else { "generated motions" },
            engine.backend.describe(),
            split.items.len(),
            split.ids,
            split.skipped.len(),
            batches * BATCH,
            args.repeats,
            args.seed
        );
    }
    let pb = if args.quiet {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::new((args.repeats * batches) as u64);
        pb.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} batches {elapsed} (eta {eta}) {msg}").unwrap());
        pb
    };
    let opts = EvalOptions { repeats: args.repeats, seed: args.seed, mm: args.mm, mode, max_batches: args.batches };
    let report = protocol::run(&mut engine, &evaluator, &split, &words, &mean, &std, &opts, |p| {
        pb.set_position((p.repeat * p.batches + p.batch) as u64);
        if let Some(s) = p.repeat_seconds {
            pb.println(format!("repetition {}/{}: {s:.1} s", p.repeat + 1, args.repeats));
        }
    });
    pb.finish_and_clear();
    let report = report?;
    let json = serde_json::to_string_pretty(&report)?;
    if let Some(out) = &args.out {
        crate::io::write_atomic(out, json.as_bytes())?;
    }
    if args.json {
        println!("{json}");
    } else {
        let name = weights.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        print!("{}", table(&report, &name));
    }
    Ok(())
}

/// `0.499±.003`: three decimals, the interval without its leading zero (the paper's style).
fn cell(s: Option<Stat>) -> String {
    match s {
        None => "-".into(),
        Some(s) => {
            let ci = format!("{:.3}", s.ci);
            format!("{:.3}±{}", s.mean, ci.strip_prefix('0').unwrap_or(&ci))
        }
    }
}

/// The report in Table 1's layout.
pub fn table(r: &Report, model: &str) -> String {
    let row = |name: &str, s: &RowSummary| -> String {
        let mut cols = vec![format!("{name:<24}")];
        cols.extend(s.r_precision.iter().map(|&x| format!("{:<12}", cell(Some(x)))));
        cols.push(format!("{:<12}", cell(s.fid)));
        cols.push(format!("{:<12}", cell(Some(s.matching_score))));
        cols.push(format!("{:<12}", cell(s.diversity)));
        cols.push(cell(s.multimodality));
        cols.join(" ").trim_end().to_string() + "\n"
    };
    let n = r.repeats.len();
    let secs: Vec<f64> = r.repeats.iter().map(|x| x.seconds).collect();
    let mean_s = secs.iter().sum::<f64>() / n.max(1) as f64;
    let gen_s = r.repeats.iter().map(|x| x.generate_seconds).sum::<f64>() / n.max(1) as f64;
    let ev_s = r.repeats.iter().map(|x| x.evaluator_seconds).sum::<f64>() / n.max(1) as f64;
    let texts = r.repeats.first().map(|x| x.texts).unwrap_or(0);
    let end_first: usize = r.repeats.iter().map(|x| x.end_first).sum();
    let what = if r.mode == Mode::VqReconstruction { format!("{model} (VQ-VAE reconstruction)") } else { model.to_string() };
    let mut s = String::new();
    s.push_str(&format!("{:<24} {:<38} {:<12} {:<12} {:<12} {}\n", "Methods", "R-Precision ↑", "FID ↓", "MM-Dist ↓", "Diversity →", "MModality ↑"));
    s.push_str(&format!("{:<24} {:<12} {:<12} {:<12}\n", "", "Top-1", "Top-2", "Top-3"));
    s.push_str(&row("Real motion", &r.real));
    s.push_str(&row(&what, &r.generated));
    s.push_str(&format!(
        "{n} repetition(s) × {texts} texts, seed {}: {mean_s:.1} s per repetition ({} {gen_s:.1} s, evaluator {ev_s:.1} s); mean ± 95% interval (1.96·std/√{n})\n",
        r.seed,
        if r.mode == Mode::VqReconstruction { "VQ-VAE" } else { "generation" }
    ));
    if end_first > 0 {
        s.push_str(&format!("{end_first} generation(s) drew END first and were given the official single code [1]\n"));
    }
    if r.generated.diversity.is_none() {
        s.push_str(&format!("Diversity needs more than {} texts per repetition (the official function asserts so)\n", metrics::diversity_times(texts)));
    }
    s
}

fn ints(store: &WeightStore, name: &str, batch: Option<usize>) -> anyhow::Result<Vec<usize>> {
    let (shape, v) = store.i32s(name)?;
    if shape.len() != 1 || batch.is_some_and(|b| shape[0] != b) {
        bail!("{}: `{name}` must be [B] int32{}, got shape {shape:?}", store.path.display(), batch.map(|b| format!(" with B = {b}")).unwrap_or_default());
    }
    v.iter()
        .map(|&x| usize::try_from(x).ok().filter(|&x| x > 0).ok_or_else(|| anyhow::anyhow!("{}: `{name}` holds {x}; lengths are at least 1", store.path.display())))
        .collect()
}

/// Runs `attt2m eval-embed`.
pub fn run_eval_embed(args: &EvalEmbedArgs) -> anyhow::Result<()> {
    super::paths::check_outputs(&[("--evaluator", &args.evaluator), ("--inputs", &args.inputs)], &[("--out", &args.out)])?;
    super::paths::check_ext("--out", &args.out, "safetensors")?;
    let io = WeightStore::open(&args.inputs)?;
    let word_embs = io.f32("word_embs")?;
    let pos_ohot = io.f32("pos_ohot")?;
    let motions = io.f32("motions")?;
    let batch = word_embs.shape.first().copied();
    let cap_lens = ints(&io, "cap_lens", batch)?;
    let m_lens = ints(&io, "m_lens", batch)?;
    for (name, t) in [("word_embs", &word_embs), ("pos_ohot", &pos_ohot), ("motions", &motions)] {
        if t.shape.len() != 3 || Some(t.shape[0]) != batch {
            bail!("{}: `{name}` must be [B, ·, ·] with the B of word_embs ({}), got {:?}", args.inputs.display(), batch.map_or("none: it is a scalar".into(), |b| b.to_string()), t.shape);
        }
        if let Some(i) = t.data.iter().position(|v| !v.is_finite()) {
            bail!("{}: `{name}` holds a non-finite value at element {i}", args.inputs.display());
        }
    }
    let x = CoInputs { word_embs: &word_embs, pos_ohot: &pos_ohot, cap_lens: &cap_lens, motions: &motions, m_lens: &m_lens };
    let (text, motion) = if args.cpu {
        let mut b = CpuBackend::new();
        let e = load_evaluator_on(&mut b, &args.evaluator)?;
        e.co_embeddings(&mut b, &x)
    } else {
        let gpu = Arc::new(Gpu::new(args.adapter.as_deref())?);
        let mut b = crate::backend::GpuBackend::tuned(gpu, WeightDType::F32)?;
        let e = load_evaluator_on(&mut b, &args.evaluator)?;
        e.co_embeddings(&mut b, &x)
    }
    .with_context(|| format!("{}: the inputs", args.inputs.display()))?;
    let mut tensors = BTreeMap::new();
    tensors.insert("text_embedding".to_string(), StoredTensor::from_f32(&text.shape, &text.data));
    tensors.insert("motion_embedding".to_string(), StoredTensor::from_f32(&motion.shape, &motion.data));
    write_safetensors(&args.out, &tensors, &BTreeMap::new())?;
    note!("wrote {}: text_embedding {:?}, motion_embedding {:?}", args.out.display(), text.shape, motion.shape);
    Ok(())
}

/// Reads an `N × D` float `.npy` as f64.
fn embeddings(path: &Path) -> anyhow::Result<(usize, usize, Vec<f64>)> {
    let (shape, data) = read_npy_f64(path)?;
    let [n, d] = shape[..] else { bail!("{}: expected embeddings of shape (N, D), got {shape:?}", path.display()) };
    if n == 0 || d == 0 {
        bail!("{}: empty embeddings {shape:?}", path.display());
    }
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        bail!("{}: non-finite value at row {}, column {}", path.display(), i / d, i % d);
    }
    Ok((n, d, data))
}

/// What `attt2m metrics` reports.
#[derive(Debug, Default, serde::Serialize)]
pub struct MetricsReport {
    /// FID between --reference and --generated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fid: Option<f64>,
    /// Top-1, 2, 3 R-precision (fractions) of --text vs --motion.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_precision: Option<[f64; TOP_K]>,
    /// The hits behind them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_precision_counts: Option<[usize; TOP_K]>,
    /// The mean matched distance (MM-Dist).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub matching_score: Option<f64>,
    /// Diversity of --generated (null when it has 100 rows or fewer and no pairs are given).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diversity: Option<Option<f64>>,
    /// Diversity of --reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diversity_reference: Option<Option<f64>>,
}

/// Runs `attt2m metrics`.
pub fn run_metrics(args: &MetricsArgs) -> anyhow::Result<()> {
    let mut r = MetricsReport::default();
    if args.text.is_none() && args.reference.is_none() {
        bail!("nothing to compute: give --text and --motion (R-precision, MM-Dist) and/or --reference and --generated (FID, Diversity)");
    }
    if let (Some(tp), Some(mp)) = (&args.text, &args.motion) {
        let (n, d, t) = embeddings(tp)?;
        let (nm, dm, m) = embeddings(mp)?;
        if (n, d) != (nm, dm) {
            bail!("{} is {n} × {d} but {} is {nm} × {dm}: text and motion embeddings pair row by row", tp.display(), mp.display());
        }
        if !n.is_multiple_of(BATCH) {
            bail!("{}: {n} rows is not a multiple of {BATCH} (R-precision ranks within batches of {BATCH}, in order)", tp.display());
        }
        let mut hits = [0usize; TOP_K];
        let mut sum = 0.0;
        for b in 0..n / BATCH {
            let rows = b * BATCH * d..(b + 1) * BATCH * d;
            let (h, s) = metrics::r_precision(&t[rows.clone()], &m[rows], d, TOP_K);
            hits.iter_mut().zip(&h).for_each(|(a, x)| *a += x);
            sum += s;
        }
        r.r_precision = Some(hits.map(|h| h as f64 / n as f64));
        r.r_precision_counts = Some(hits);
        r.matching_score = Some(sum / n as f64);
    }
    if let (Some(ap), Some(bp)) = (&args.reference, &args.generated) {
        let (na, da, a) = embeddings(ap)?;
        let (nb, db, b) = embeddings(bp)?;
        if da != db {
            bail!("{} has {da} columns but {} has {db}", ap.display(), bp.display());
        }
        r.fid = Some(metrics::fid(&a, &b, da)?);
        match &args.diversity_pairs {
            Some(p) => {
                let pairs: [Vec<usize>; 2] = serde_json::from_str(&crate::io::read_text(p)?).with_context(|| format!("{}: expected [[first…], [second…]]", p.display()))?;
                if pairs[0].len() != pairs[1].len() || pairs[0].is_empty() {
                    bail!("{}: the two index lists must be non-empty and of one length", p.display());
                }
                for (file, n) in [(ap, na), (bp, nb)] {
                    if let Some(i) = pairs.iter().flatten().find(|&&i| i >= n) {
                        bail!("{}: index {i} is outside the {n} rows of {}", p.display(), file.display());
                    }
                }
                r.diversity_reference = Some(Some(metrics::diversity_with_pairs(&a, da, &pairs[0], &pairs[1])));
                r.diversity = Some(Some(metrics::diversity_with_pairs(&b, db, &pairs[0], &pairs[1])));
            }
            None => {
                let mut rng = Rng::new(protocol::derive_seed(args.seed, &[]));
                r.diversity_reference = Some(metrics::diversity(&a, da, metrics::diversity_times(na), &mut rng));
                r.diversity = Some(metrics::diversity(&b, db, metrics::diversity_times(nb), &mut rng));
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        if let Some(f) = r.fid {
            println!("FID             {f:.6}");
        }
        if let (Some(p), Some(c)) = (r.r_precision, r.r_precision_counts) {
            println!("R-precision     top-1 {:.4} top-2 {:.4} top-3 {:.4} (hits {c:?})", p[0], p[1], p[2]);
        }
        if let Some(m) = r.matching_score {
            println!("MM-Dist         {m:.6}");
        }
        let div = |v: Option<Option<f64>>| v.map(|d| d.map(|x| format!("{x:.6}")).unwrap_or_else(|| "- (needs more than 100 rows)".into()));
        if let Some(d) = div(r.diversity) {
            println!("Diversity       {d} (generated)");
        }
        if let Some(d) = div(r.diversity_reference) {
            println!("Diversity       {d} (reference)");
        }
    }
    Ok(())
}
