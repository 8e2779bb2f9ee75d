//! Which adapter to open (`--adapter`, `$ATTT2M_ADAPTER`, else the best device type), and the
//! fixed subgroup width the subgroup kernels are built for.

use crate::error::{Error, Result};

/// Every adapter wgpu can see, as `(name, backend, device type)`.
pub fn list_adapters() -> Vec<wgpu::AdapterInfo> {
    let instance = instance();
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(|a| a.get_info())
        .collect()
}

/// An instance over the compute-capable native backends (Vulkan, Metal, DX12); `WGPU_BACKEND`
/// overrides (`WGPU_BACKEND=gl`: OpenGL 4.3+ / GLES 3.1 compute, e.g. Mesa's llvmpipe). GL is not
/// chosen by default: it has no subgroups, so only the portable kernels run there.
fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        desc.backends = wgpu::Backends::PRIMARY;
    }
    wgpu::Instance::new(desc)
}

/// The adapter `want` (or `$ATTT2M_ADAPTER` when `want` is None) names, as the first whose name
/// contains it case-insensitively; otherwise a real GPU before a CPU one.
pub(super) fn pick(want: Option<&str>) -> Result<wgpu::Adapter> {
    let env = std::env::var("ATTT2M_ADAPTER").ok();
    let want = want.map(str::to_string).or(env).filter(|s| !s.is_empty());
    let instance = instance();
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    // GL adapters only where asked for (`WGPU_BACKEND=gl`): without subgroups they run the
    // portable kernels.
    let gl_ok = std::env::var_os("WGPU_BACKEND").is_some() || std::env::var_os("ATTT2M_ALLOW_GL").is_some();
    let adapters: Vec<_> = adapters.into_iter().filter(|a| a.get_info().backend != wgpu::Backend::Gl || gl_ok).collect();
    let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
    let adapter = match &want {
        Some(w) => {
            let wl = w.to_lowercase();
            adapters
                .into_iter()
                .find(|a| a.get_info().name.to_lowercase().contains(&wl))
                .ok_or_else(|| {
                    Error::NoAdapter(format!(" matching `{w}` (available: {})", if names.is_empty() { "none".into() } else { names.join(", ") }))
                })?
        }
        None => {
            let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
                wgpu::DeviceType::DiscreteGpu => 0,
                wgpu::DeviceType::IntegratedGpu => 1,
                wgpu::DeviceType::VirtualGpu => 2,
                wgpu::DeviceType::Other => 3,
                wgpu::DeviceType::Cpu => 4,
            };
            let mut v = adapters;
            v.sort_by_key(rank);
            let why = match std::env::var("WGPU_BACKEND") {
                Ok(b) => format!(" for WGPU_BACKEND={b} (unset it to search Vulkan, Metal and DX12)"),
                Err(_) => String::new(),
            };
            v.into_iter().next().ok_or(Error::NoAdapter(why))?
        }
    };
    Ok(adapter)
}

/// The subgroup width of [`Gpu::lanes`]: the adapter's, where it is fixed at a width the subgroup
/// kernels are built for and divides the workgroup size, where shaders have subgroup operations
/// (`subgroup_ops`, [`Gpu::subgroup_ops`]); else 0.
pub(super) fn fixed_lanes(info: &wgpu::AdapterInfo, subgroup_ops: bool) -> u32 {
    let (min, max) = (info.subgroup_min_size, info.subgroup_max_size);
    if subgroup_ops && min == max && crate::gpu::shaders::LANE_WIDTHS.contains(&min) && super::WG.is_multiple_of(min) {
        min
    } else {
        0
    }
}
