//! The GPU runtime: adapter and device ([`context`]), shader sources and pipeline cache
//! ([`shaders`]), and planned forward passes ([`graph`], [`plan`], [`pass`]) whose dispatches'
//! binding ranges are checked as they are recorded ([`bounds`]).

mod adapter;
pub mod bounds;
pub mod choice;
pub mod context;
mod fuse;
mod guard;
pub mod graph;
mod memory;
pub mod options;
pub mod pass;
pub mod plan;
mod pool;
mod probe;
pub use pool::{PASS_CACHE_BYTES, PASS_CACHE_ENTRIES};
pub mod shaders;
pub mod tuned;
mod textures;
pub mod weights;

pub use choice::{Choices, OpClass, Variant};
pub use adapter::list_adapters;
pub(crate) use bounds::Bind;
pub use context::{required_features, required_limits, BoundsChecks, Gpu, KernelFamily, Unchecked};
pub use graph::{BufRef, GTensor, Graph};
pub use memory::host_available;
pub use options::{AdapterFilter, AdapterProfile, BackendKind, DeviceKind, RuntimeOptions};
pub use pass::PassCacheStats;
pub use shaders::Kernel;
pub use weights::{texture_row, GpuWeight, WeightDType, WeightMemory};

/// Invocations per workgroup used by every 1-D kernel; shaders declare the same number as `WG`.
pub const WG: u32 = 64;
/// Most workgroups in one dispatch dimension (WebGPU and Vulkan minimum limit).
pub const MAX_GROUPS_PER_DIM: u32 = 65535;

/// Dispatch size for `invocations` threads of `WG`, folded into 2-D when it exceeds
/// 65535 groups. Shaders rebuild the linear id from `num_workgroups`.
pub fn groups_for(invocations: usize) -> [u32; 3] {
    groups_of(invocations.div_ceil(WG as usize))
}

/// Dispatch size for `groups` workgroups (of a kernel's own size), folded into 2-D like
/// [`groups_for`]; the shader's linear group id is `wid.y * nwg.x + wid.x`.
pub fn groups_of(groups: usize) -> [u32; 3] {
    let groups = groups.max(1) as u64;
    if groups <= MAX_GROUPS_PER_DIM as u64 {
        [groups as u32, 1, 1]
    } else {
        let y = groups.div_ceil(MAX_GROUPS_PER_DIM as u64);
        let x = groups.div_ceil(y);
        [x as u32, y as u32, 1]
    }
}
