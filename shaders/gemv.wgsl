// Decode-shaped linear layer (a few rows, GEMV_MAX_M at most): one invocation per output column
// streams that weight row contiguously and reuses it for up to 4 input rows at a time. On llvmpipe this
// per-invocation contiguous read pattern is the fast one. Same params and variants as matmul.wgsl.

const GEMV_MAX_M: u32 = 8u;

#include linear_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let col = linear_id(wid, nwg, lid);
    if (col >= p.n) { return; }
    let base = col * p.w_stride4;
    let kb_n = (p.k + 3u) / 4u;
    // Rows in blocks of 4 with register accumulators (no private arrays: llvmpipe spills them);
    // the weight row is re-streamed once per block, from cache.
    for (var r0 = 0u; r0 < p.m; r0 += 4u) {
        var a0 = 0.0; var a1 = 0.0; var a2 = 0.0; var a3 = 0.0;
        let r1 = min(r0 + 1u, p.m - 1u); let r2 = min(r0 + 2u, p.m - 1u); let r3 = min(r0 + 3u, p.m - 1u);
        if (p.m - r0 == 1u) {
            // One row (batch-1 decode): four independent accumulator chains hide FMA latency.
            var kb = 0u;
            for (; kb + 4u <= kb_n; kb += 4u) {
                a0 += dot(x4_any(r0, kb * 4u), w4(base + kb));
                a1 += dot(x4_any(r0, kb * 4u + 4u), w4(base + kb + 1u));
                a2 += dot(x4_any(r0, kb * 4u + 8u), w4(base + kb + 2u));
                a3 += dot(x4_any(r0, kb * 4u + 12u), w4(base + kb + 3u));
            }
            for (; kb < kb_n; kb++) { a0 += dot(x4_any(r0, kb * 4u), w4(base + kb)); }
            a0 = (a0 + a1) + (a2 + a3);
        } else {
            for (var kb = 0u; kb < kb_n; kb++) {
                let wv = w4(base + kb);
                a0 += dot(x4_any(r0, kb * 4u), wv);
                a1 += dot(x4_any(r1, kb * 4u), wv);
                a2 += dot(x4_any(r2, kb * 4u), wv);
                a3 += dot(x4_any(r3, kb * 4u), wv);
            }
        }
        store(r0, col, a0); store(r0 + 1u, col, a1); store(r0 + 2u, col, a2); store(r0 + 3u, col, a3);
    }
}
