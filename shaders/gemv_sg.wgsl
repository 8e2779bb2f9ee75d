// Decode-shaped linear layer, subgroup variant for 8-lane subgroups (llvmpipe). As gemv.wgsl (each
// invocation streams GEMV_SG_COLS weight rows), but the input vector is loaded cooperatively: lane l
// loads quad l of each 32-input chunk and the subgroup broadcasts it, an eighth of the per-lane input
// loads. Same params and variants as matmul.wgsl.

const GEMV_SG_COLS: u32 = 8u;

#include linear_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let col = linear_id(wid, nwg, lid) * GEMV_SG_COLS;
    // Only whole subgroups may leave early: every lane takes part in the broadcasts.
    if (col - lane * GEMV_SG_COLS >= p.n) { return; }
    let c = cols8(col);
    let kb_n = (p.k + 3u) / 4u;
    let chunks = kb_n / 8u;
    for (var r = 0u; r < p.m; r++) {
        var lo = vec4<f32>(0.0);
        var hi = vec4<f32>(0.0);
        for (var ch = 0u; ch < chunks; ch++) {
            let kb0 = ch * 8u;
            let xl = x4_any(r, (kb0 + lane) * 4u);
            // Unrolled: subgroupBroadcast takes a constant lane.
            { let xv = subgroupBroadcast(xl, 0u); lo += dots4(xv, c.lo, kb0 + 0u); hi += dots4(xv, c.hi, kb0 + 0u); }
            { let xv = subgroupBroadcast(xl, 1u); lo += dots4(xv, c.lo, kb0 + 1u); hi += dots4(xv, c.hi, kb0 + 1u); }
            { let xv = subgroupBroadcast(xl, 2u); lo += dots4(xv, c.lo, kb0 + 2u); hi += dots4(xv, c.hi, kb0 + 2u); }
            { let xv = subgroupBroadcast(xl, 3u); lo += dots4(xv, c.lo, kb0 + 3u); hi += dots4(xv, c.hi, kb0 + 3u); }
            { let xv = subgroupBroadcast(xl, 4u); lo += dots4(xv, c.lo, kb0 + 4u); hi += dots4(xv, c.hi, kb0 + 4u); }
            { let xv = subgroupBroadcast(xl, 5u); lo += dots4(xv, c.lo, kb0 + 5u); hi += dots4(xv, c.hi, kb0 + 5u); }
            { let xv = subgroupBroadcast(xl, 6u); lo += dots4(xv, c.lo, kb0 + 6u); hi += dots4(xv, c.hi, kb0 + 6u); }
            { let xv = subgroupBroadcast(xl, 7u); lo += dots4(xv, c.lo, kb0 + 7u); hi += dots4(xv, c.hi, kb0 + 7u); }
        }
        // The last, partial chunk: per-lane loads.
        for (var kb = chunks * 8u; kb < kb_n; kb++) {
            let xv = x4_any(r, kb * 4u);
            lo += dots4(xv, c.lo, kb);
            hi += dots4(xv, c.hi, kb);
        }
        store8(r, col, lo, hi);
    }
}
