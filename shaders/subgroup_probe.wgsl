// The subgroup width a device executes, measured once when it opens (gpu/probe.rs): each
// invocation of one workgroup writes how many invocations its subgroup sums over, its lane and
// the subgroup_size builtin. A driver may report one fixed size and run another (lavapipe at
// LP_NATIVE_VECTOR_WIDTH=1024/2048 reports 32/64 lanes and runs 16): the kernels are built for
// what runs.

@group(0) @binding(0) var<storage, read_write> out: array<vec4<u32>>;

@compute @workgroup_size(WG)
fn main(@builtin(local_invocation_index) li: u32, @builtin(subgroup_invocation_id) lane: u32,
        @builtin(subgroup_size) size: u32) {
    let members = subgroupAdd(1u);
    // The lowest local index in the subgroup, by a broadcast from lane 0.
    let first = subgroupBroadcast(li, 0u);
    out[li] = vec4<u32>(members, lane, size, first);
}
