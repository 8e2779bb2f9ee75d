//! `attt2m selftest` and `attt2m bench`: every operator on this adapter, checked against the
//! scalar reference and timed.

use crate::diag::{self, cases, Outcome};
use crate::gpu::Gpu;
use std::sync::Arc;

/// Options of `attt2m selftest`.
#[derive(clap::Args, Debug)]
pub struct SelftestArgs {
    /// Adapter to use (substring of its name); default: `$ATTT2M_ADAPTER`, else the best found.
    #[arg(long)]
    pub adapter: Option<String>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Tiny shapes instead of the model's real sizes (seconds).
    #[arg(long)]
    pub quick: bool,
}

/// Options of `attt2m bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Adapter to use (substring of its name).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Repetitions per kernel measurement.
    #[arg(long, default_value_t = 10, value_parser = super::repetitions)]
    pub reps: usize,
    /// Skip the scalar reference timings.
    #[arg(long)]
    pub no_reference: bool,
    /// Only operators whose name (or kernel group: matmul, gemv, conv1d, attention, ...) contains this.
    #[arg(long)]
    pub filter: Option<String>,
    /// Also run text-to-motion end to end on synthetic weights of the released shapes.
    #[arg(long)]
    pub e2e: bool,
    /// Only the end-to-end part (implies --e2e).
    #[arg(long)]
    pub e2e_only: bool,
    /// Codes per sequence in the end-to-end runs (END is masked until then; 1 to 50, the
    /// released model's cap).
    #[arg(long, default_value_t = 50, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=50))]
    pub codes: usize,
    /// Batch sizes of the end-to-end runs.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1, 8], value_parser = super::batch_size)]
    pub batches: Vec<usize>,
    /// Store weights as f16 in the end-to-end runs.
    #[arg(long)]
    pub f16: bool,
}

/// Runs the selftest; errors (non-zero exit) if any operator is out of tolerance.
pub fn run_selftest(args: &SelftestArgs) -> anyhow::Result<()> {
    let gpu = Arc::new(Gpu::new(args.adapter.as_deref())?);
    let list = if args.quick { cases::quick() } else { cases::full() };
    let mut outcomes: Vec<Outcome> = Vec::new();
    for c in &list {
        for variant in diag::variants(c, &gpu) {
            outcomes.push(diag::run_case(c, &gpu, 3, true, variant)?);
        }
    }
    // Every selftest case is checked: an unchecked one counts as failed.
    let failed = outcomes.iter().filter(|o| o.pass != Some(true)).count();
    if args.json {
        let j = serde_json::json!({ "adapter": gpu.describe(), "subgroups": diag::tune::describe_lanes(&gpu), "runs": diag::tune::describe(&diag::tune::choices_for(&gpu, None)?), "pass": failed == 0, "operators": outcomes });
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!("adapter: {}", gpu.describe());
        println!("{}", diag::tune::describe_lanes(&gpu));
        println!("runs: {}", diag::tune::describe(&diag::tune::choices_for(&gpu, None)?));
        print!("{}", diag::table(&outcomes, None));
        println!("{} operators, {} passed, {} failed", outcomes.len(), outcomes.len() - failed, failed);
    }
    if failed > 0 {
        anyhow::bail!("{failed} operator(s) out of tolerance on {}", gpu.info.name);
    }
    Ok(())
}

/// Kernel benchmark: every op at the model's sizes, with the copy bandwidth as the yardstick.
pub fn run_bench(args: &BenchArgs) -> anyhow::Result<()> {
    let gpu = Arc::new(Gpu::new(args.adapter.as_deref())?);
    // The memory roof: the fastest copy kernel this device has.
    let probe = cases::copy_probe();
    let mut copy_gbps: Option<f64> = None;
    for v in diag::variants(&probe, &gpu) {
        if let Some(g) = diag::run_case(&probe, &gpu, args.reps, false, v)?.gbps {
            copy_gbps = Some(copy_gbps.map_or(g, |c| c.max(g)));
        }
    }
    let peaks = diag::roofline::Peaks { copy_gbps: copy_gbps.unwrap_or(0.0), fma_gflops: diag::roofline::fma_gflops(&gpu, args.reps)? };
    if !args.json {
        println!("adapter: {}", gpu.describe());
        println!("{}", diag::tune::describe_lanes(&gpu));
        println!("runs: {}", diag::tune::describe(&diag::tune::choices_for(&gpu, None)?));
        println!("roofline: copy bandwidth {:.2} GB/s (fastest WGSL copy kernel, 32 MiB), FMA rate {:.2} GFLOP/s (fma_peak.wgsl); `roof` is each row's share of the bound that limits it", peaks.copy_gbps, peaks.fma_gflops);
    }
    let mut outcomes = Vec::new();
    if !args.e2e_only {
        for c in cases::full().iter().filter(|c| args.filter.as_deref().is_none_or(|f| c.op.contains(f) || c.kernel.contains(f))) {
            for variant in diag::variants(c, &gpu) {
                let mut o = diag::run_case(c, &gpu, args.reps, !args.no_reference, variant)?;
                o.roof = diag::roofline::place(&peaks, o.flops, o.bytes, o.gpu_ms / 1e3);
                outcomes.push(o);
            }
        }
        if !args.json {
            print!("{}", diag::table(&outcomes, copy_gbps));
        }
    }
    let mut e2e = Vec::new();
    if args.e2e || args.e2e_only {
        e2e = crate::diag::e2e::run(&gpu, args.f16, args.codes, &args.batches, !args.json)?;
    }
    if args.json {
        let j = serde_json::json!({ "adapter": gpu.describe(), "subgroups": diag::tune::describe_lanes(&gpu), "runs": diag::tune::describe(&diag::tune::choices_for(&gpu, None)?), "copy_gbps": copy_gbps, "roofline": peaks, "kernels": outcomes, "end_to_end": e2e });
        println!("{}", serde_json::to_string_pretty(&j)?);
    }
    Ok(())
}
