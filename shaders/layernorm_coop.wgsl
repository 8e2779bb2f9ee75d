// LayerNorm over the last dimension for GPUs (the coalesced family): one workgroup per row, its
// invocations striding over the channels (coalesced reads), sums reduced in workgroup memory.
// Same two passes as layernorm.wgsl (mean, then biased variance, eps inside the sqrt); same params.

#include layernorm_io

var<workgroup> part: array<f32, WG>;

// The workgroup's sum of `v`, in every invocation.
fn workgroup_sum(lid: u32, v: f32) -> f32 {
    part[lid] = v;
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        workgroupBarrier();
        if (lid < s) { part[lid] += part[lid + s]; }
    }
    workgroupBarrier();
    let total = part[0];
    // Every invocation has read the total before the next call overwrites it.
    workgroupBarrier();
    return total;
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    // One row per workgroup: the early return is uniform, so the barriers are too.
    let row = wid.y * nwg.x + wid.x;
    if (row >= p.rows) { return; }
    let base = p.x_offset + row * p.x_stride;
    var sum = 0.0;
    for (var i = lid; i < p.c; i += WG) { sum += x[base + i]; }
    let mean = workgroup_sum(lid, sum) / f32(p.c);
    var var_sum = 0.0;
    for (var i = lid; i < p.c; i += WG) { let d = x[base + i] - mean; var_sum += d * d; }
    let inv = 1.0 / sqrt(workgroup_sum(lid, var_sum) / f32(p.c) + p.eps);
    let ob = row * p.c;
    for (var i = lid; i < p.c; i += WG) {
        out[ob + i] = (x[base + i] - mean) * inv * gamma[i] + beta[i];
    }
}
