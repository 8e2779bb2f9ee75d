//! Diagnostics shared by `attt2m selftest`, `attt2m bench` and `benches/`: every operator at the
//! model's real sizes, run on the device and in the scalar reference, checked and timed.

pub mod cases;
pub mod e2e;
pub mod roofline;
pub mod tune;

use crate::backend::{Backend, CpuBackend, GpuBackend};
use crate::gpu::{Gpu, WeightDType};
use crate::{Result, Tensor};
use std::sync::Arc;
use std::time::Instant;

/// What a case's throughput is measured in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Work {
    /// Floating-point operations per run (reported as GFLOP/s), and the bytes it must move.
    Flops(f64, f64),
    /// Bytes moved per run (reported as GB/s), and the floating-point operations on them.
    Bytes(f64, f64),
}

impl Work {
    /// (FLOPs, bytes) per run.
    pub fn amounts(&self) -> (f64, f64) {
        match *self {
            Work::Flops(f, b) | Work::Bytes(b, f) => (f, b),
        }
    }
}

/// One operator at one shape.
pub struct Case {
    /// Operator, in the model's terms ("body-part attention", "GELU", ...).
    pub op: &'static str,
    /// The kernel group that computes it ("matmul", "attention", "kv attention", ...): which
    /// variants apply ([`SUBGROUP_OPS`] and the other lists).
    pub kernel: &'static str,
    /// Shape, human-readable.
    pub shape: String,
    /// Weight storage on the device.
    pub dtype: WeightDType,
    /// Tolerance: `|gpu - ref| <= atol + rtol |ref|`.
    pub atol: f32,
    /// Relative tolerance.
    pub rtol: f32,
    /// Work per run.
    pub work: Work,
    /// Records the op `reps` times on a backend; returns the last output and the seconds the
    /// pass took to run (setup excluded).
    pub run: CaseRun,
}

/// A case's body: records the op `reps` times, returns the last output and the seconds it took.
pub type CaseRun = Box<dyn Fn(&mut dyn DynRun, usize) -> Result<(Tensor, f64)>>;

/// Object-safe face of the two backends, so a case is written once for both.
pub trait DynRun {
    /// Runs `f` on the CPU backend.
    fn cpu(&mut self) -> Option<&mut CpuBackend>;
    /// Runs `f` on the GPU backend.
    fn gpu(&mut self) -> Option<&mut GpuBackend>;
}

struct OnCpu(CpuBackend);
struct OnGpu(GpuBackend);
impl DynRun for OnCpu {
    fn cpu(&mut self) -> Option<&mut CpuBackend> {
        Some(&mut self.0)
    }
    fn gpu(&mut self) -> Option<&mut GpuBackend> {
        None
    }
}
impl DynRun for OnGpu {
    fn cpu(&mut self) -> Option<&mut CpuBackend> {
        None
    }
    fn gpu(&mut self) -> Option<&mut GpuBackend> {
        Some(&mut self.0)
    }
}

/// Dispatches a generic closure to whichever backend `r` holds.
#[macro_export]
macro_rules! on_backend {
    ($r:expr, |$b:ident| $body:expr) => {
        if let Some($b) = $r.gpu() {
            $body
        } else {
            let $b = $r.cpu().unwrap();
            $body
        }
    };
}

/// The outcome of one case.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Outcome {
    /// Operator.
    pub op: String,
    /// Shape.
    pub shape: String,
    /// Weight dtype on the device.
    pub dtype: String,
    /// Kernel family: `portable`, `coalesced` (GPU-shaped) or `subgroup` (fixed-width subgroups).
    pub kernels: String,
    /// Largest |gpu - ref| (None when not checked).
    pub max_abs_err: Option<f32>,
    /// Tolerance description.
    pub tolerance: String,
    /// Whether every element was within tolerance (None: not checked, `bench --no-reference`).
    pub pass: Option<bool>,
    /// Device time per run, milliseconds.
    pub gpu_ms: f64,
    /// Reference time per run, milliseconds (None when not run).
    pub cpu_ms: Option<f64>,
    /// GFLOP/s on the device (matmul-like ops).
    pub gflops: Option<f64>,
    /// GB/s on the device (memory-bound ops).
    pub gbps: Option<f64>,
    /// FLOPs and bytes of one run (what the roofline weighs).
    pub flops: f64,
    pub bytes: f64,
    /// Where the run stands against the device's roofline ([`roofline::place`]), once measured.
    pub roof: Option<roofline::Roof>,
}

/// Device time per repetition: the difference of a 1-rep and an `reps`-rep pass, so submit and
/// readback overhead cancel.
fn time_gpu(case: &Case, gpu: &Arc<Gpu>, reps: usize, variant: Variant) -> Result<(Tensor, f64)> {
    let mut backend = GpuBackend::new(gpu.clone(), case.dtype);
    backend.use_choices(&crate::gpu::Choices::uniform(variant, crate::gpu::choice::Why::Forced));
    let mut r = OnGpu(backend);
    let (out, _) = (case.run)(&mut r, 1)?; // warm-up: pipelines compiled, buffers pooled
    let (_, one) = (case.run)(&mut r, 1)?;
    let (_, many) = (case.run)(&mut r, reps)?;
    let per = if reps > 1 { ((many - one) / (reps - 1) as f64).max(many / reps as f64 * 0.05) } else { one };
    Ok((out, per * 1e3))
}

pub use crate::gpu::KernelFamily as Family;

/// Kernel groups with a subgroup variant beside the portable one.
pub const SUBGROUP_OPS: &[&str] = &["matmul", "gemv", "conv1d", "attention", "kv attention", "codebook", "layernorm"];
/// Ops with a coalesced kernel variant beside the portable one.
pub const COALESCED_OPS: &[&str] = &["matmul", "gemv", "conv1d", "layernorm", "codebook"];
/// Ops with a subgroup variant that reads weights 32 bytes per load (`gemv_wide`, `W_WIDE`).
pub const WIDE_OPS: &[&str] = &["matmul", "gemv", "conv1d", "codebook"];
/// Ops whose weights (or KV cache) can be in a texture (see [`Gpu::textures`]).
pub const TEXTURE_OPS: &[&str] = &["matmul", "gemv", "conv1d", "kv attention"];

pub use crate::gpu::Variant;

/// The kernel variants to run `case` with on `gpu`: portable, plus coalesced, subgroup, wide and
/// texture where they apply (coalesced runs on any device, so CPU devices check it too).
pub fn variants(case: &Case, gpu: &Gpu) -> Vec<Variant> {
    let mut v = vec![Variant::PORTABLE];
    if COALESCED_OPS.contains(&case.kernel) {
        v.push(Variant { family: Family::Coalesced, wide: false, texture: false });
    }
    if (gpu.lanes != 0) && SUBGROUP_OPS.contains(&case.kernel) {
        v.push(Variant { family: Family::Subgroup, wide: false, texture: false });
    }
    if gpu.wide && WIDE_OPS.contains(&case.kernel) {
        v.push(Variant { family: Family::Subgroup, wide: true, texture: false });
    }
    if gpu.textures && TEXTURE_OPS.contains(&case.kernel) {
        v.push(Variant { family: Family::Subgroup, wide: true, texture: true });
    }
    v
}

/// Runs a case with one kernel variant (subgroup falls back to portable where the device has no
/// fixed-width subgroups): device result and time, optionally the reference and the check.
pub fn run_case(case: &Case, gpu: &Arc<Gpu>, reps: usize, check: bool, variant: Variant) -> Result<Outcome> {
    let variant = if variant.family == Family::Subgroup && (gpu.lanes == 0) { Variant::PORTABLE } else { variant };
    let (got, gpu_ms) = time_gpu(case, gpu, reps, variant)?;
    let (mut max_abs_err, mut pass, mut cpu_ms) = (None, None, None);
    if check {
        let (want, secs) = (case.run)(&mut OnCpu(CpuBackend::new()), 1)?;
        cpu_ms = Some(secs * 1e3);
        let mut worst = 0f32;
        let mut ok = got.shape == want.shape;
        for (g, w) in got.data.iter().zip(&want.data) {
            let e = (g - w).abs();
            worst = worst.max(e);
            // NaN fails: not `e > tol`.
            if !matches!(e.partial_cmp(&(case.atol + case.rtol * w.abs())), Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)) {
                ok = false;
            }
        }
        pass = Some(ok);
        max_abs_err = Some(worst);
    }
    let secs = gpu_ms / 1e3;
    let (gflops, gbps) = match case.work {
        Work::Flops(f, _) => (Some(f / secs / 1e9), None),
        Work::Bytes(b, _) => (None, Some(b / secs / 1e9)),
    };
    let (flops, bytes) = case.work.amounts();
    Ok(Outcome {
        op: case.op.into(),
        shape: case.shape.clone(),
        dtype: format!("{:?}", case.dtype).to_lowercase(),
        kernels: variant.label().into(),
        max_abs_err,
        tolerance: format!("{:.0e}+{:.0e}|ref|", case.atol, case.rtol),
        pass,
        gpu_ms,
        cpu_ms,
        gflops,
        gbps,
        flops,
        bytes,
        roof: None,
    })
}

/// A plain-text table of outcomes: each row's throughput, and with a roofline measured
/// ([`roofline::place`]) the fraction of the roof that bounds it (`mem` or `fma`).
pub fn table(outcomes: &[Outcome], copy_gbps: Option<f64>) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "{:<22} {:<34} {:<4} {:<9} {:>10} {:>14} {:>5} {:>9} {:>9} {:>14} {:>7} {:>9}", "op", "shape", "w", "kernels", "max|err|", "tolerance", "ok", "gpu ms", "ref ms", "throughput", "%copy", "roof");
    for o in outcomes {
        let tp = match (o.gflops, o.gbps) {
            (Some(g), _) => format!("{g:.2} GFLOP/s"),
            (_, Some(b)) => format!("{b:.2} GB/s"),
            _ => "-".into(),
        };
        let pct = match (o.gbps, copy_gbps) {
            (Some(b), Some(c)) if c > 0.0 => format!("{:.0}%", 100.0 * b / c),
            _ => "".into(),
        };
        let roof = o.roof.map_or(String::new(), |r| format!("{:.0}% {}", 100.0 * r.fraction, if r.bound == "memory" { "mem" } else { "fma" }));
        let _ = writeln!(
            s,
            "{:<22} {:<34} {:<4} {:<9} {:>10} {:>14} {:>5} {:>9.3} {:>9} {:>14} {:>7} {:>9}",
            o.op,
            o.shape,
            o.dtype,
            o.kernels,
            o.max_abs_err.map_or("-".into(), |e| format!("{e:.2e}")),
            o.tolerance,
            match o.pass {
                Some(true) => "pass",
                Some(false) => "FAIL",
                None => "-",
            },
            o.gpu_ms,
            o.cpu_ms.map_or("-".into(), |t| format!("{t:.2}")),
            tp,
            pct,
            roof
        );
    }
    s
}

/// Random input helper for cases.
pub fn rand(seed: u64, shape: &[usize], scale: f32) -> Tensor {
    crate::Rng::new(seed).tensor(shape, scale)
}

/// Records `op` `reps` times on `b`, runs the pass and reads the last output; returns it with the
/// seconds from the first recorded op to the end of the readback (on the CPU backend the ops run
/// eagerly, so that is the reference's compute time).
pub fn repeat<B: Backend>(b: &mut B, reps: usize, mut op: impl FnMut(&mut B) -> B::T) -> Result<(Tensor, f64)> {
    let t = Instant::now();
    let mut last = op(b);
    for _ in 1..reps {
        last = op(b);
    }
    let out = b.read(&[&last])?.remove(0);
    Ok((out, t.elapsed().as_secs_f64()))
}
