//! Every runtime knob of the engine as one options struct: which adapter, which kernel families
//! and layouts, bounds checks, pipelining, autotuning. A library sets the fields; the CLI starts
//! from [`RuntimeOptions::from_env`], where the `ATTT2M_*` variables override the defaults.
//! (`ATTT2M_SHADER_DIR`, a kernel-development directory read once per process, stays an
//! environment variable.)

use super::BoundsChecks;
use crate::error::{Error, Result};
use std::path::PathBuf;

/// A graphics API, as wgpu calls them (the crate's own names, so its API does not follow wgpu's).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum BackendKind {
    /// Vulkan (Linux, Windows, Android; Mesa lavapipe).
    Vulkan,
    /// Metal (macOS, iOS).
    Metal,
    /// Direct3D 12 (Windows).
    Dx12,
    /// OpenGL / GLES compute (no subgroups: the portable kernels).
    Gl,
}

impl BackendKind {
    pub(crate) fn of(b: wgpu::Backend) -> Option<Self> {
        match b {
            wgpu::Backend::Vulkan => Some(BackendKind::Vulkan),
            wgpu::Backend::Metal => Some(BackendKind::Metal),
            wgpu::Backend::Dx12 => Some(BackendKind::Dx12),
            wgpu::Backend::Gl => Some(BackendKind::Gl),
            _ => None,
        }
    }
}

/// What kind of device an adapter is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DeviceKind {
    /// A discrete GPU.
    DiscreteGpu,
    /// A GPU sharing the host's memory.
    IntegratedGpu,
    /// A virtualised GPU.
    VirtualGpu,
    /// A CPU (Mesa lavapipe / llvmpipe).
    Cpu,
    /// Anything else.
    Other,
}

impl DeviceKind {
    pub(crate) fn of(t: wgpu::DeviceType) -> Self {
        match t {
            wgpu::DeviceType::DiscreteGpu => DeviceKind::DiscreteGpu,
            wgpu::DeviceType::IntegratedGpu => DeviceKind::IntegratedGpu,
            wgpu::DeviceType::VirtualGpu => DeviceKind::VirtualGpu,
            wgpu::DeviceType::Cpu => DeviceKind::Cpu,
            wgpu::DeviceType::Other => DeviceKind::Other,
        }
    }
}

/// Which kernel and layout choices a device gets by default: by its device type (`Auto`), or
/// forced to those of one device class on any adapter (`ATTT2M_ADAPTER_PROFILE`), so the choices
/// a GPU makes run, and are tested, where there is no GPU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum AdapterProfile {
    /// By the adapter's device type: CPU devices get [`AdapterProfile::Cpu`], every other
    /// [`AdapterProfile::Gpu`].
    #[default]
    Auto,
    /// A GPU's: coalesced linear layers, subgroup kernels elsewhere where subgroups have one
    /// fixed width (vec4 loads), weights in buffers, row-major, staged uploads, pipelined steps.
    Gpu,
    /// A CPU device's (lavapipe): subgroup kernels with 32-byte words, interleaved weights in
    /// textures, KV caches in textures, weights written in place through a mapping.
    Cpu,
    /// The portable kernels only (no subgroups, no 32-byte words, buffer weights, row-major).
    Portable,
}

impl AdapterProfile {
    /// Its name (`ATTT2M_ADAPTER_PROFILE`'s values).
    pub fn label(self) -> &'static str {
        match self {
            AdapterProfile::Auto => "auto",
            AdapterProfile::Gpu => "gpu",
            AdapterProfile::Cpu => "cpu",
            AdapterProfile::Portable => "portable",
        }
    }
}

/// Which adapter to open: every criterion given must hold; among those left, a real GPU comes
/// before a CPU one. `index` counts the adapters meeting the other criteria, in enumeration order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AdapterFilter {
    /// A substring of the adapter's name (case-insensitive).
    pub name: Option<String>,
    /// The n-th adapter matching the rest.
    pub index: Option<usize>,
    /// Only this graphics API.
    pub backend: Option<BackendKind>,
    /// Only this kind of device.
    pub device_type: Option<DeviceKind>,
}

/// Every runtime knob. `Default` is the engine's own choice for each (what a device gets
/// without any `ATTT2M_*` variable); set fields with `..RuntimeOptions::default()`, so new
/// knobs do not break the build.
#[derive(Clone, Debug, PartialEq)]
pub struct RuntimeOptions {
    /// Which adapter (`--adapter`, `ATTT2M_ADAPTER`).
    pub adapter: AdapterFilter,
    /// Whether GL adapters may be chosen (`ATTT2M_ALLOW_GL`; also when `WGPU_BACKEND` is set).
    pub allow_gl: bool,
    /// Which kernels keep wgpu's bounds checks (`ATTT2M_CHECKED=1/0`).
    pub bounds_checks: BoundsChecks,
    /// Subgroup operations where the adapter has them (`ATTT2M_SUBGROUPS=0` turns them off).
    pub subgroups: bool,
    /// 64-bit f16 weight loads (`ATTT2M_INT64=0`).
    pub int64: bool,
    /// 32-byte weight words in the subgroup kernels (`ATTT2M_WIDE=0`).
    pub wide: bool,
    /// The interleaved weight layout (`ATTT2M_INTERLEAVE=0`).
    pub interleave: bool,
    /// Weights in textures on CPU devices (`ATTT2M_TEXTURES=0`).
    pub textures: bool,
    /// KV caches in textures (`ATTT2M_KV_TEXTURES=0`).
    pub kv_textures: bool,
    /// Kernels writing their matmul's input texture (`ATTT2M_FUSE_TEXTURES=0`).
    pub fuse_textures: bool,
    /// Weights written in place through a mapping on CPU devices (`ATTT2M_DIRECT_UPLOAD=0`).
    pub direct_upload: bool,
    /// Force the coalesced family on (true) or the CPU-shaped ones (false); None: by device
    /// (`ATTT2M_COALESCED=1/0`).
    pub coalesced: Option<bool>,
    /// Keep one decode step in flight; None: on GPUs (`ATTT2M_PIPELINE=1/0`).
    pub pipeline: Option<bool>,
    /// Use the kernels `attt2m tune` cached for this adapter (`ATTT2M_TUNE=0` turns it off).
    pub tune: bool,
    /// The tune cache file; None: none is read (the command line's default is
    /// `$XDG_CACHE_HOME/attt2m/tune.json`, [`default_tune_cache`]; `ATTT2M_TUNE_CACHE`).
    pub tune_cache: Option<PathBuf>,
    /// Print pass timings (1), or time every dispatch (2) (`ATTT2M_PROFILE`).
    pub profile: u8,
    /// The device class whose choices run (`ATTT2M_ADAPTER_PROFILE=gpu|cpu|portable|auto`).
    pub adapter_profile: AdapterProfile,
    /// Kernel development: every shader from this directory instead of the embedded copies
    /// (`ATTT2M_SHADER_DIR`; see [`crate::gpu::shaders::load_shader_dir`]).
    pub shader_dir: Option<PathBuf>,
    /// The graphics APIs searched for adapters; None: Vulkan, Metal and DX12 (`WGPU_BACKEND`,
    /// e.g. `gl`).
    pub backends: Option<wgpu::Backends>,
    /// Tests only: run every dispatch on its own with each buffer bound at exactly the range its
    /// launcher states, inside poison, and fail a pass whose kernels write past it
    /// (`ATTT2M_GUARD_BAND=1`; gpu/guard.rs). Slow.
    pub guard_band: bool,
}

impl Default for RuntimeOptions {
    fn default() -> Self {
        RuntimeOptions {
            adapter: AdapterFilter::default(),
            allow_gl: false,
            bounds_checks: BoundsChecks::Launchers,
            subgroups: true,
            int64: true,
            wide: true,
            interleave: true,
            textures: true,
            kv_textures: true,
            fuse_textures: true,
            direct_upload: true,
            coalesced: None,
            pipeline: None,
            tune: true,
            tune_cache: None,
            profile: 0,
            adapter_profile: AdapterProfile::Auto,
            guard_band: false,
            shader_dir: None,
            backends: None,
        }
    }
}

/// `$XDG_CACHE_HOME/attt2m/tune.json` (else `~/.cache/attt2m/tune.json`), where `attt2m tune`
/// keeps what it measured.
pub fn default_tune_cache() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME").filter(|p| !p.is_empty()).map(PathBuf::from).or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("attt2m").join("tune.json"))
}

/// A switch variable: `1` on, `0` off, unset or empty the default; anything else is an error
/// naming it (a misspelt value must not silently pick a side).
fn flag(name: &str) -> Result<Option<bool>> {
    match std::env::var(name).as_deref() {
        Err(std::env::VarError::NotPresent) | Ok("") => Ok(None),
        Ok("1") => Ok(Some(true)),
        Ok("0") => Ok(Some(false)),
        Ok(v) => Err(Error::invalid(format!("{name}={v}: expected 1 (on) or 0 (off)"))),
        Err(std::env::VarError::NotUnicode(v)) => Err(Error::invalid(format!("{name}={}: expected 1 (on) or 0 (off)", v.to_string_lossy()))),
    }
}

impl RuntimeOptions {
    /// The defaults with the `ATTT2M_*` variables (and `WGPU_BACKEND`) applied: the CLI's way.
    pub fn from_env() -> Result<Self> {
        let mut o = RuntimeOptions::default();
        o.adapter.name = std::env::var("ATTT2M_ADAPTER").ok().filter(|s| !s.is_empty());
        o.allow_gl = std::env::var_os("WGPU_BACKEND").is_some() || std::env::var_os("ATTT2M_ALLOW_GL").is_some();
        o.bounds_checks = match std::env::var("ATTT2M_CHECKED").as_deref() {
            Err(_) | Ok("") => BoundsChecks::Launchers,
            Ok("1") => BoundsChecks::All,
            // SAFETY: the documented measurement switch of the command line (docs/architecture.md);
            // the engine's own maps are in range.
            Ok("0") => unsafe { BoundsChecks::none() },
            Ok(v) => return Err(Error::invalid(format!("ATTT2M_CHECKED={v}: expected 1 (bounds checks in every kernel) or 0 (in none)"))),
        };
        for (name, field) in [
            ("ATTT2M_SUBGROUPS", &mut o.subgroups),
            ("ATTT2M_INT64", &mut o.int64),
            ("ATTT2M_WIDE", &mut o.wide),
            ("ATTT2M_INTERLEAVE", &mut o.interleave),
            ("ATTT2M_TEXTURES", &mut o.textures),
            ("ATTT2M_KV_TEXTURES", &mut o.kv_textures),
            ("ATTT2M_FUSE_TEXTURES", &mut o.fuse_textures),
            ("ATTT2M_DIRECT_UPLOAD", &mut o.direct_upload),
            ("ATTT2M_TUNE", &mut o.tune),
            ("ATTT2M_GUARD_BAND", &mut o.guard_band),
        ] {
            if let Some(v) = flag(name)? {
                *field = v;
            }
        }
        o.adapter_profile = match std::env::var("ATTT2M_ADAPTER_PROFILE").as_deref() {
            Err(_) | Ok("") | Ok("auto") => AdapterProfile::Auto,
            Ok("gpu") => AdapterProfile::Gpu,
            Ok("cpu") => AdapterProfile::Cpu,
            Ok("portable") => AdapterProfile::Portable,
            Ok(v) => return Err(Error::invalid(format!("ATTT2M_ADAPTER_PROFILE={v}: expected gpu, cpu, portable or auto"))),
        };
        o.coalesced = flag("ATTT2M_COALESCED")?;
        o.pipeline = flag("ATTT2M_PIPELINE")?;
        o.tune_cache = std::env::var_os("ATTT2M_TUNE_CACHE").filter(|p| !p.is_empty()).map(PathBuf::from).or_else(default_tune_cache);
        o.shader_dir = std::env::var_os("ATTT2M_SHADER_DIR").filter(|d| !d.is_empty()).map(PathBuf::from);
        o.backends = std::env::var("WGPU_BACKEND").ok().filter(|b| !b.is_empty()).map(|b| wgpu::Backends::from_comma_list(&b));
        o.profile = match std::env::var("ATTT2M_PROFILE").as_deref() {
            Err(std::env::VarError::NotPresent) | Ok("") | Ok("0") => 0,
            Ok("1") => 1,
            Ok("2") => 2,
            Ok(v) => return Err(Error::invalid(format!("ATTT2M_PROFILE={v}: expected 1 (pass timings), 2 (every dispatch timed) or 0 (off)"))),
            Err(_) => return Err(Error::invalid("ATTT2M_PROFILE: expected 1, 2 or 0")),
        };
        Ok(o)
    }

    /// [`RuntimeOptions::from_env`], with `name` (a CLI's `--adapter`) over `ATTT2M_ADAPTER`.
    pub fn from_env_with_adapter(name: Option<&str>) -> Result<Self> {
        let mut o = Self::from_env()?;
        if let Some(n) = name.filter(|n| !n.is_empty()) {
            o.adapter.name = Some(n.to_string());
        }
        Ok(o)
    }
}
