//! The cache `attt2m tune` writes (its measuring lives in [`crate::diag::tune`]): entries keyed
//! by the real adapter (backend, vendor and device id, driver, name, subgroup range), its
//! capabilities, the crate and wgpu versions and a hash of the shader sources, each with the
//! winning variant per operator class. Opening a model applies a matching entry
//! ([`choices_for`]); any change to the adapter, driver, build or kernels makes it miss (the
//! adapter profile's defaults are always safe).

use super::choice::Why;
use super::{Choices, Gpu, OpClass, Variant};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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
    /// SHA-256 of what the candidates depend on (the device's capabilities and the adapter
    /// profile's default per class) and of every shader source.
    pub kernels_hash: String,
}

impl TuneKey {
    /// The key of `gpu` with this build's kernels.
    pub fn of(gpu: &Gpu) -> TuneKey {
        use sha2::{Digest, Sha256};
        let i = &gpu.info;
        let mut h = Sha256::new();
        // The candidates are the profile's default and the variants the device runs: the same
        // for the same capabilities and build.
        h.update(format!("lanes {} subgroup ops {} int64 {} wide {} textures {} words32 {};", gpu.lanes, gpu.subgroup_ops, gpu.int64, gpu.wide, gpu.textures, gpu.words32));
        let profile = Choices::for_gpu(gpu);
        for class in OpClass::ALL {
            h.update(format!("{}:{:?};", class.label(), profile.of(class)));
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
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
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

    /// The entry for `key`.
    pub fn find(&self, key: &TuneKey) -> Option<&TuneEntry> {
        self.entries.iter().rev().find(|e| &e.key == key)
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

