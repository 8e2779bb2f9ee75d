//! Which adapter to open (`--adapter`, `$ATTT2M_ADAPTER`, else the best device type), and the
//! fixed subgroup width the subgroup kernels are built for.

use super::options::{AdapterFilter, BackendKind, DeviceKind};
use crate::error::{Error, Result};

/// Every adapter wgpu can see, as `(name, backend, device type)`.
pub fn list_adapters(backends: Option<wgpu::Backends>) -> Vec<wgpu::AdapterInfo> {
    let instance = instance(backends);
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(|a| a.get_info())
        .collect()
}

/// An instance over the compute-capable native backends (Vulkan, Metal, DX12), or `backends`
/// (`gl`: OpenGL 4.3+ / GLES 3.1 compute, e.g. Mesa's llvmpipe; the command line reads
/// `WGPU_BACKEND`). GL is not chosen by default: it has no subgroups, so only the portable
/// kernels run there. No variable is read here.
fn instance(backends: Option<wgpu::Backends>) -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends.unwrap_or(wgpu::Backends::PRIMARY);
    wgpu::Instance::new(desc)
}

/// The adapter `filter` picks: of those meeting its name (a case-insensitive substring),
/// backend and device type, the `index`-th in enumeration order, or else a real GPU before a CPU
/// one. GL adapters only with `allow_gl` (`WGPU_BACKEND=gl`): without subgroups they run the
/// portable kernels.
pub(super) fn pick(filter: &AdapterFilter, allow_gl: bool, backends: Option<wgpu::Backends>) -> Result<wgpu::Adapter> {
    let instance = instance(backends);
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let adapters: Vec<_> = adapters.into_iter().filter(|a| a.get_info().backend != wgpu::Backend::Gl || allow_gl).collect();
    let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
    let wanted = |a: &wgpu::Adapter| {
        let i = a.get_info();
        filter.name.as_ref().is_none_or(|w| i.name.to_lowercase().contains(&w.to_lowercase()))
            && filter.backend.is_none_or(|b| BackendKind::of(i.backend) == Some(b))
            && filter.device_type.is_none_or(|t| DeviceKind::of(i.device_type) == t)
    };
    let mut v: Vec<_> = adapters.into_iter().filter(wanted).collect();
    let described = {
        let mut parts = Vec::new();
        if let Some(n) = &filter.name {
            parts.push(format!("matching `{n}`"));
        }
        if let Some(b) = filter.backend {
            parts.push(format!("on {b:?}"));
        }
        if let Some(t) = filter.device_type {
            parts.push(format!("of type {t:?}"));
        }
        if let Some(i) = filter.index {
            parts.push(format!("at index {i}"));
        }
        parts.join(" ")
    };
    let none = || {
        let mut why = if described.is_empty() { String::new() } else { format!(" {described}") };
        if !described.is_empty() {
            why.push_str(&format!(" (available: {})", if names.is_empty() { "none".into() } else { names.join(", ") }));
        }
        if let Some(b) = backends {
            why.push_str(&format!(" on {b:?} (WGPU_BACKEND; unset it to search Vulkan, Metal and DX12)"));
        }
        Error::NoAdapter(why)
    };
    if let Some(i) = filter.index {
        return if i < v.len() { Ok(v.swap_remove(i)) } else { Err(none()) };
    }
    if filter.name.is_none() {
        let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            wgpu::DeviceType::Other => 3,
            wgpu::DeviceType::Cpu => 4,
        };
        v.sort_by_key(rank);
    }
    v.into_iter().next().ok_or_else(none)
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
