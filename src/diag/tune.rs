//! `attt2m tune`: times each operator class's candidate kernel variants at the model's sizes on
//! this adapter, keeps the fastest that passes its reference check, and stores every measurement
//! in a small cache file keyed by the real adapter (backend, vendor and device id, driver, name,
//! subgroup range), the crate and wgpu versions, and a hash of the candidate list and shader
//! sources. [`crate::engine::Engine::open`] applies a matching entry; any change to the adapter,
//! driver, build or kernels makes it miss (candidate 0, the adapter profile's default, is
//! always safe).

use super::{cases, run_case, variants, Case};
use crate::gpu::choice::Why;
use crate::gpu::{Choices, Gpu, OpClass, Variant, WeightDType};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The wgpu major version the kernels are compiled through (part of the cache key).
pub const WGPU_VERSION: &str = "30";

/// What a cache entry is valid for.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TuneKey {
    /// `Vulkan`, `Metal`, ...
    pub backend: String,
    /// PCI vendor id.
    pub vendor: u32,
    /// PCI device id.
    pub device: u32,
    /// Adapter name.
    pub name: String,
    /// Driver name and info.
    pub driver: String,
    /// Subgroup size range.
    pub subgroups: (u32, u32),
    /// This crate's version.
    pub crate_version: String,
    /// wgpu's.
    pub wgpu_version: String,
    /// SHA-256 of the candidate list and every shader source.
    pub kernels_hash: String,
}

impl TuneKey {
    /// The key of `gpu` with this build's kernels.
    pub fn of(gpu: &Gpu) -> TuneKey {
        use sha2::{Digest, Sha256};
        let i = &gpu.info;
        let mut h = Sha256::new();
        for class in OpClass::ALL {
            for v in candidates(gpu, class) {
                h.update(format!("{}:{:?};", class.label(), v));
            }
        }
        for (stem, _) in crate::gpu::shaders::SOURCES {
            h.update(stem.as_bytes());
            h.update(crate::gpu::shaders::source(stem).as_bytes());
        }
        let hash: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
        TuneKey {
            backend: format!("{:?}", i.backend),
            vendor: i.vendor,
            device: i.device,
            name: i.name.clone(),
            driver: format!("{} {}", i.driver, i.driver_info),
            subgroups: (i.subgroup_min_size, i.subgroup_max_size),
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            wgpu_version: WGPU_VERSION.to_string(),
            kernels_hash: hash,
        }
    }
}

/// One timed candidate at one shape.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Measurement {
    /// Operator class.
    pub class: OpClass,
    /// The case (op and shape).
    pub case: String,
    /// Candidate.
    pub variant: Variant,
    /// Device time per run, ms.
    pub ms: f64,
    /// Whether it matched the reference.
    pub pass: bool,
}

/// A cache entry: the winners and everything measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TuneEntry {
    /// What it is valid for.
    pub key: TuneKey,
    /// The winning variant per class.
    pub choices: Vec<(OpClass, Variant)>,
    /// Every measurement.
    pub measurements: Vec<Measurement>,
}

/// The cache file: one entry per adapter and build.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TuneCache {
    /// Entries, newest last.
    pub entries: Vec<TuneEntry>,
}

/// The cache file's path: `$ATTT2M_TUNE_CACHE`, else `$XDG_CACHE_HOME/attt2m/tune.json`, else
/// `~/.cache/attt2m/tune.json`.
pub fn default_cache_path() -> Option<PathBuf> {
    std::env::var_os("ATTT2M_TUNE_CACHE").filter(|p| !p.is_empty()).map(PathBuf::from).or_else(crate::gpu::options::default_tune_cache)
}

/// The largest tune cache read (an entry is a few KB; thousands of adapters and builds fit).
pub const MAX_CACHE_BYTES: u64 = 16 << 20;

impl TuneCache {
    /// Reads `path`: a missing file is an empty cache; anything but a regular file of at most
    /// [`MAX_CACHE_BYTES`] holding a cache (a FIFO, `/dev/zero`, a corrupt file) is an error naming
    /// it, before anything proportional to it is read.
    pub fn load(path: &Path) -> Result<TuneCache> {
        match std::fs::metadata(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(TuneCache::default()),
            Err(e) => return Err(Error::io(path, e)),
            Ok(m) if !m.is_file() => return Err(Error::format(path, "is not a regular file; a tune cache is a JSON file (delete it or run `attt2m tune` again)")),
            Ok(m) if m.len() > MAX_CACHE_BYTES => {
                return Err(Error::format(path, format!("is {} bytes; a tune cache is at most {} MiB (delete it or run `attt2m tune` again)", m.len(), MAX_CACHE_BYTES >> 20)))
            }
            Ok(_) => {}
        }
        let bytes = crate::io::read_file(path)?;
        serde_json::from_slice(&bytes).map_err(|e| Error::format(path, format!("not a tune cache ({e}); delete it or run `attt2m tune` again")))
    }

    /// [`TuneCache::load`] for the commands that only use the cache: an unusable cache is a
    /// warning (the adapter profile's kernels run, as with no cache), never a failure; `attt2m
    /// tune` replaces it.
    pub fn load_or_warn(path: &Path) -> TuneCache {
        TuneCache::load(path).unwrap_or_else(|e| {
            log::warn!("warning: ignoring the tune cache: {e}");
            TuneCache::default()
        })
    }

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

    /// The entry for `key`.
    pub fn find(&self, key: &TuneKey) -> Option<&TuneEntry> {
        self.entries.iter().rev().find(|e| &e.key == key)
    }

    /// Replaces the entry of the same key.
    pub fn put(&mut self, entry: TuneEntry) {
        self.entries.retain(|e| e.key != entry.key);
        self.entries.push(entry);
    }
}

/// The choices a cache entry makes (the profile's for classes it does not name), clamped to what
/// `gpu` runs.
pub fn choices_of(entry: &TuneEntry, gpu: &Gpu, path: &Path) -> Choices {
    let mut c = Choices::for_gpu(gpu);
    for (class, v) in &entry.choices {
        c.set(*class, v.clamp(gpu));
    }
    c.why = Why::Tuned(path.display().to_string());
    c
}

/// The choices for `gpu`: a matching entry of the cache at `path` (default
/// [`RuntimeOptions::tune_cache`](crate::gpu::RuntimeOptions); none: no cache is read)
/// unless tuning is off ([`RuntimeOptions::tune`](crate::gpu::RuntimeOptions), `ATTT2M_TUNE=0`),
/// else the adapter profile's defaults.
pub fn choices_for(gpu: &Gpu, path: Option<&Path>) -> Result<Choices> {
    let path = match path.map(Path::to_path_buf).or_else(|| gpu.options.tune_cache.clone()) {
        Some(p) if gpu.options.tune => p,
        _ => return Ok(Choices::for_gpu(gpu)),
    };
    let cache = TuneCache::load_or_warn(&path);
    Ok(match cache.find(&TuneKey::of(gpu)) {
        Some(e) => choices_of(e, gpu, &path),
        None => Choices::for_gpu(gpu),
    })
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

/// A backend on `gpu` running the kernels [`choices_for`] picks (the tune cache's, else the
/// adapter profile's): what `generate`, the stage commands and the library use.
pub fn backend(gpu: Arc<Gpu>, dtype: WeightDType) -> Result<crate::backend::GpuBackend> {
    let choices = choices_for(&gpu, None)?;
    let mut b = crate::backend::GpuBackend::new(gpu, dtype);
    b.use_choices(&choices);
    Ok(b)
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
