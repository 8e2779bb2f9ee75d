//! `attt2m tune`: times each operator class's candidate kernel variants at the model's sizes on
//! this adapter, keeps the fastest that passes its reference check, and stores every measurement
//! in the tune cache ([`crate::gpu::tuned`]: its types and the lookup that opening a model does;
//! candidate 0, the adapter profile's default, is always safe).

use super::{cases, run_case, variants, Case};
use crate::gpu::choice::Why;
use crate::gpu::{Choices, Gpu, OpClass, Variant, WeightDType};
use crate::{Error, Result};
use std::path::Path;
use std::sync::Arc;

// The cache's types and its lookup are the runtime's: opening a model reads them.
pub use crate::gpu::tuned::*;

/// Writing the cache: `attt2m tune` only.
impl TuneCache {
    /// Writes `path` atomically (temporary file, then rename), creating its directory.
    pub fn save(&self, path: &Path) -> Result<()> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let text = serde_json::to_vec_pretty(self).map_err(|e| Error::invalid(format!("tune cache: {e}")))?;
        crate::io::write_atomic(path, &text)
    }

    /// Reads the cache at `path`, changes it with `f`, and writes it back, holding an exclusive
    /// lock on `PATH.lock` throughout, so concurrent updates do not lose each other's entries. A
    /// corrupt cache is started afresh.
    pub fn update(path: &Path, f: impl FnOnce(&mut TuneCache)) -> Result<()> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let lock_path = path.with_extension("json.lock");
        let lock = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&lock_path).map_err(|e| Error::io(&lock_path, e))?;
        lock.lock().map_err(|e| Error::io(&lock_path, e))?;
        let mut cache = TuneCache::load(path).unwrap_or_default();
        f(&mut cache);
        let saved = cache.save(path);
        let _ = lock.unlock();
        saved
    }

    /// Replaces the entry of the same key.
    pub fn put(&mut self, entry: TuneEntry) {
        self.entries.retain(|e| e.key != entry.key);
        self.entries.push(entry);
    }
}

/// The candidates of `class` on `gpu`: the profile's default first (the safe one), then every
/// other variant the class's kernels have there.
pub fn candidates(gpu: &Gpu, class: OpClass) -> Vec<Variant> {
    let default = Choices::for_gpu(gpu).of(class);
    let mut v = vec![default];
    for (c, _) in class_cases(class).iter().take(1) {
        for x in variants(c, gpu).into_iter().map(|x| x.for_class(class)) {
            if !v.contains(&x) {
                v.push(x);
            }
        }
    }
    v
}

/// The shapes a class is timed at, with how often each runs per generated motion (a decode step's
/// shapes about once per code, the prompt's once).
pub fn class_cases(class: OpClass) -> Vec<(Case, f64)> {
    use crate::ops::{Act, MaskKind};
    use WeightDType::F16;
    match class {
        OpClass::Linear => vec![
            (cases::linear_case(1, 1024, 4096, F16, Act::Gelu), 50.0),
            (cases::linear_case(1, 4096, 1024, F16, Act::None), 50.0),
            (cases::linear_case(77, 512, 2048, F16, Act::QuickGelu), 1.0),
            (cases::linear_case(51, 1024, 1024, F16, Act::None), 1.0),
        ],
        OpClass::Conv => vec![(cases::conv_case(200, 512, 512, cases::spec(3, 1, 9, 9), F16), 1.0), (cases::conv_case(64, 640, 512, cases::spec(4, 2, 1, 1), F16), 1.0)],
        OpClass::Norm => vec![(cases::layernorm_case(1, 1024), 50.0), (cases::layernorm_case(77, 512), 1.0), (cases::layernorm_case(51, 1024), 1.0)],
        OpClass::Attention => vec![
            (cases::kv_attention_case("decode", cases::att(1, 1, 51, 16, 64, MaskKind::Causal, 50), 51), 50.0),
            (cases::attention_case("clip", cases::att(1, 77, 77, 8, 64, MaskKind::Causal, 0), 77), 1.0),
            (cases::attention_case("body-part", cases::att(196, 28, 28, 4, 32, MaskKind::Additive, 0), 28), 1.0),
        ],
    }
}

/// A candidate replaces the profile's default only when it is this much faster (timings on a busy
/// host move by more than a few per cent between runs).
pub const MARGIN: f64 = 0.95;

/// Times every class's candidates on `gpu` (`reps` per measurement; `progress` prints a line per
/// candidate) and returns the entry to cache. A candidate that fails its reference check at any
/// shape is out; the default (candidate 0) stays unless another is [`MARGIN`] of its time or less.
pub fn tune(gpu: &Arc<Gpu>, reps: usize, progress: bool) -> Result<TuneEntry> {
    let mut choices = Vec::new();
    let mut measurements = Vec::new();
    for class in OpClass::ALL {
        let cases = class_cases(class);
        let mut best: Option<(f64, Variant)> = None;
        for v in candidates(gpu, class) {
            let (mut cost, mut ok) = (0.0, true);
            for (case, weight) in &cases {
                // Cases without this variant (e.g. no texture form) run what the variant falls back to.
                let o = run_case(case, gpu, reps, true, v)?;
                ok &= o.pass == Some(true);
                cost += weight * o.gpu_ms;
                measurements.push(Measurement { class, case: format!("{} {}", case.op, case.shape), variant: v, ms: o.gpu_ms, pass: o.pass == Some(true) });
            }
            if progress {
                log::info!("  {:<10} {:<10} {:>10.2} ms (weighted){}", class.label(), v.label(), cost, if ok { "" } else { "  (fails its check: out)" });
            }
            // The first that passes is the default; later ones must beat the best by the margin.
            if ok && best.is_none_or(|(b, _)| cost < b * MARGIN) {
                best = Some((cost, v));
            }
        }
        let (_, winner) = best.ok_or_else(|| Error::Gpu(format!("tune: no {} kernel passes its check on {}", class.label(), gpu.info.name)))?;
        choices.push((class, winner));
    }
    Ok(TuneEntry { key: TuneKey::of(gpu), choices, measurements })
}

/// One line naming each class's variant and why (`selftest`, `bench`, `tune`).
pub fn describe(c: &Choices) -> String {
    let classes: Vec<String> = OpClass::ALL.iter().map(|&k| format!("{}={}", k.label(), c.of(k).label())).collect();
    let why = match &c.why {
        Why::Profile(p) => format!("adapter profile: {p}"),
        Why::Forced => "forced by ATTT2M_* variables".to_string(),
        Why::Tuned(p) => format!("measured by `attt2m tune`, cache {p}"),
    };
    format!("{} ({why})", classes.join(" "))
}

/// One line on the subgroup kernels: the width they are built for, or why there are none.
pub fn describe_lanes(gpu: &Gpu) -> String {
    let (min, max) = (gpu.info.subgroup_min_size, gpu.info.subgroup_max_size);
    let line = match (gpu.lanes, gpu.subgroup_ops) {
        (0, false) => "no subgroup operations: portable and coalesced kernels only".to_string(),
        (0, true) => format!("subgroups of {min}..{max} lanes (not one fixed width): no subgroup-broadcast kernels, subgroup reductions only"),
        (l, _) => format!("subgroup kernels built for LANES={l} (adapter subgroups {min}..{max})"),
    };
    match &gpu.lanes_note {
        Some(note) => format!("{line}; {note}, measured when the device opened"),
        None => line,
    }
}
