// Decode-shaped linear layer (a few rows, GEMV_MAX_M at most). Each invocation computes GEMV_COLS
// neighbouring output columns: llvmpipe turns every storage load into a per-lane scalar loop, so the
// input vector, loaded once per k-block and shared by the columns, would otherwise cost as much as
// the weights. Each weight row is still streamed contiguously by one invocation. Same params and
// variants as matmul.wgsl.

const GEMV_MAX_M: u32 = 8u;
const GEMV_COLS: u32 = 8u;

#include linear_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let col = linear_id(wid, nwg, lid) * GEMV_COLS;
    if (col >= p.n) { return; }
    let c = cols8(col);
    let kb_n = (p.k + 3u) / 4u;
    for (var r = 0u; r < p.m; r++) {
        var lo = vec4<f32>(0.0);
        var hi = vec4<f32>(0.0);
        for (var kb = 0u; kb < kb_n; kb++) {
            let xv = x4_any(r, kb * 4u);
            lo += dots4(xv, c.lo, kb);
            hi += dots4(xv, c.hi, kb);
        }
        store8(r, col, lo, hi);
    }
}
