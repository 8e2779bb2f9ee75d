// Decode-shaped linear layer for GPUs (the coalesced family): a workgroup computes GEMV_COOP_COLS
// output columns. Its invocations stride along k, so neighbouring invocations read neighbouring
// weight words (one coalesced transaction per column per step, where gemv.wgsl has each invocation
// walk its own rows), and each input block is loaded once for all the columns. The partial sums
// are then reduced through workgroup memory; with SG_REDUCE (adapters with subgroups, any or a
// varying size) first within each subgroup by subgroupAdd, then over the subgroups' sums (one
// barrier instead of log2(WG)). Same params and variants as matmul.wgsl.

const GEMV_COOP_COLS: u32 = 8u;

#include linear_io

var<workgroup> part_lo: array<vec4<f32>, WG>;
var<workgroup> part_hi: array<vec4<f32>, WG>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
#ifdef SG_REDUCE
        @builtin(subgroup_id) sg: u32, @builtin(num_subgroups) n_sg: u32, @builtin(subgroup_invocation_id) lane: u32,
#endif
        @builtin(local_invocation_index) lid: u32) {
    // One column block per workgroup: the early return is uniform, so the barriers below are too.
    let col = (wid.y * nwg.x + wid.x) * GEMV_COOP_COLS;
    if (col >= p.n) { return; }
    let c = cols8(col);
    let kb_n = (p.k + 3u) / 4u;
    for (var r = 0u; r < p.m; r++) {
        var lo = vec4<f32>(0.0);
        var hi = vec4<f32>(0.0);
        for (var kb = lid; kb < kb_n; kb += WG) {
            let xv = x4_any(r, kb * 4u);
            lo += dots4(xv, c.lo, kb);
            hi += dots4(xv, c.hi, kb);
        }
#ifdef SG_REDUCE
        // Subgroup sums, then lane 0 of each subgroup leaves its sum for invocation 0.
        let slo = subgroupAdd(lo);
        let shi = subgroupAdd(hi);
        if (lane == 0u) { part_lo[sg] = slo; part_hi[sg] = shi; }
        workgroupBarrier();
        if (lid == 0u) {
            var tlo = vec4<f32>(0.0);
            var thi = vec4<f32>(0.0);
            for (var i = 0u; i < n_sg; i++) { tlo += part_lo[i]; thi += part_hi[i]; }
            store8(r, col, tlo, thi);
        }
#else
        part_lo[lid] = lo;
        part_hi[lid] = hi;
        for (var s = WG / 2u; s > 0u; s >>= 1u) {
            workgroupBarrier();
            if (lid < s) {
                part_lo[lid] += part_lo[lid + s];
                part_hi[lid] += part_hi[lid + s];
            }
        }
        workgroupBarrier();
        if (lid == 0u) { store8(r, col, part_lo[0], part_hi[0]); }
#endif
        // The next row reuses the partial sums' memory.
        workgroupBarrier();
    }
}
