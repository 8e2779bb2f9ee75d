// Decode-shaped linear layer, subgroup variant (any fixed subgroup width LANES). As gemv.wgsl (each
// invocation streams GEMV_SG_COLS weight rows), but the input vector is loaded cooperatively: lane l
// loads quad l of each 4 * LANES-input chunk and the subgroup broadcasts it, 1 / LANES of the
// per-lane input loads. Same params and variants as matmul.wgsl.

const GEMV_SG_COLS: u32 = 8u;

#include linear_io
#include lanes

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(subgroup_id) sg: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let col0 = subgroup_index(wid, nwg, sg) * LANES * GEMV_SG_COLS;
    // Only whole subgroups may leave early: every lane takes part in the broadcasts.
    if (col0 >= p.n) { return; }
    let col = col0 + lane * GEMV_SG_COLS;
    let c = cols8(col);
    let kb_n = (p.k + 3u) / 4u;
    let chunks = kb_n / LANES;
    for (var r = 0u; r < p.m; r++) {
        var lo = vec4<f32>(0.0);
        var hi = vec4<f32>(0.0);
        for (var ch = 0u; ch < chunks; ch++) {
            let kb0 = ch * LANES;
            let xl = x4_any(r, (kb0 + lane) * 4u);
            // Unrolled: subgroupBroadcast takes a constant lane.
#for J in 0..LANES
            { let xv = subgroupBroadcast(xl, $(J)u); lo += dots4(xv, c.lo, kb0 + $(J)u); hi += dots4(xv, c.hi, kb0 + $(J)u); }
#endfor
        }
        // The last, partial chunk: per-lane loads.
        for (var kb = chunks * LANES; kb < kb_n; kb++) {
            let xv = x4_any(r, kb * 4u);
            lo += dots4(xv, c.lo, kb);
            hi += dots4(xv, c.hi, kb);
        }
        store8(r, col, lo, hi);
    }
}
