//! Shared test harness: one device per test binary, GPU tests serialised, closeness checks.

use attt2m::backend::{CpuBackend, GpuBackend};
use attt2m::gpu::{Gpu, KernelFamily, WeightDType};
use attt2m::Tensor;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

static GPU: OnceLock<Arc<Gpu>> = OnceLock::new();
static LOCK: Mutex<()> = Mutex::new(());

/// The shared device (lavapipe in CI). Fails loudly when there is none: tests never skip.
pub fn gpu() -> Arc<Gpu> {
    GPU.get_or_init(|| Arc::new(Gpu::new(None).unwrap_or_else(|e| panic!("{e}")))).clone()
}

/// Serialises GPU use across the tests of this binary.
pub fn lock() -> MutexGuard<'static, ()> {
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn gpu_backend(dtype: WeightDType) -> GpuBackend {
    GpuBackend::new(gpu(), dtype)
}

/// One backend per kernel family the adapter can run: the portable kernels, the coalesced ones
/// (GPU-shaped, run here too), and where subgroups have a fixed width (lavapipe: 4, 8 or 16 lanes) the subgroup
/// variants; f16 weights both as 32-bit pairs and, where shaders have 64-bit integers, as 64-bit
/// words; and in the subgroup family the kernels with 32-byte weight words (`gemv_wide`,
/// `W_WIDE`, f32 and f16), on row-major and on interleaved weights. Each is tagged
/// `family=<name> int64=<bool> wide=<bool> interleaved=<bool>`. `coalesced` / `wide`: whether the
/// op has a coalesced / wide variant (else that run would only repeat another).
#[allow(dead_code)] // not every test crate that includes the harness compares variants
pub fn gpu_variants(dtype: WeightDType, coalesced: bool, wide_op: bool) -> Vec<(String, GpuBackend)> {
    let mut v = Vec::new();
    for family in KernelFamily::ALL.into_iter().filter(|&f| coalesced || f != KernelFamily::Coalesced) {
        for (i64, wide, il, tex) in [(false, false, false, false), (true, false, false, false), (true, true, false, false), (true, true, true, false), (true, true, true, true)] {
            let mut b = gpu_backend(dtype);
            let runs = match (i64, wide) {
                (false, _) => true,
                (true, false) => b.gpu.int64 && dtype == WeightDType::F16,
                (true, true) => wide_op && family == KernelFamily::Subgroup && b.gpu.wide,
            };
            if !runs || (family == KernelFamily::Subgroup && (b.gpu.lanes == 0)) || (tex && !b.gpu.textures) {
                continue;
            }
            b.use_kernel_family(family);
            b.use_int64_loads(i64);
            b.use_wide_loads(wide);
            b.interleave = il;
            b.textures = tex;
            v.push((format!("family={} int64={i64} wide={wide} interleaved={il} texture={tex}", family.label()), b));
        }
    }
    v
}

pub fn cpu() -> CpuBackend {
    CpuBackend::new()
}

/// Asserts `|got - want| <= atol + rtol * |want|` elementwise, with a helpful message; a
/// non-finite reference value must be matched by its class (NaN by NaN, +inf by +inf, -inf by -inf).
pub fn assert_close(label: &str, got: &Tensor, want: &Tensor, atol: f32, rtol: f32) {
    assert_eq!(got.shape, want.shape, "{label}: shape");
    let mut worst = (0f32, 0usize);
    for (i, (g, w)) in got.data.iter().zip(&want.data).enumerate() {
        let same_class = if w.is_nan() { g.is_nan() } else if w.is_infinite() { g == w } else { g.is_finite() };
        assert!(same_class, "{label}: element {i}: got {g}, want {w} (a non-finite value must match the reference's class)");
        if !w.is_finite() {
            continue;
        }
        let err = (g - w).abs();
        if err - (atol + rtol * w.abs()) > worst.0 {
            worst = (err - (atol + rtol * w.abs()), i);
        }
    }
    let i = worst.1;
    assert!(
        worst.0 <= 0.0,
        "{label}: element {i} got {} want {} (|err| {} > atol {atol} + rtol {rtol} * |ref|)",
        got.data[i],
        want.data[i],
        (got.data[i] - want.data[i]).abs()
    );
}

/// Largest absolute difference.
#[allow(dead_code)]
pub fn max_abs(a: &Tensor, b: &Tensor) -> f32 {
    a.data.iter().zip(&b.data).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}
