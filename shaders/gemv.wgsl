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
    // Columns past the edge are clamped for loading and dropped at the store.
    let b0 = col * p.w_stride4;
    let b1 = min(col + 1u, p.n - 1u) * p.w_stride4;
    let b2 = min(col + 2u, p.n - 1u) * p.w_stride4;
    let b3 = min(col + 3u, p.n - 1u) * p.w_stride4;
    let b4 = min(col + 4u, p.n - 1u) * p.w_stride4;
    let b5 = min(col + 5u, p.n - 1u) * p.w_stride4;
    let b6 = min(col + 6u, p.n - 1u) * p.w_stride4;
    let b7 = min(col + 7u, p.n - 1u) * p.w_stride4;
    let kb_n = (p.k + 3u) / 4u;
    for (var r = 0u; r < p.m; r++) {
        var a0 = 0.0; var a1 = 0.0; var a2 = 0.0; var a3 = 0.0;
        var a4 = 0.0; var a5 = 0.0; var a6 = 0.0; var a7 = 0.0;
        for (var kb = 0u; kb < kb_n; kb++) {
            let xv = x4_any(r, kb * 4u);
            a0 += dot(xv, w4(b0 + kb));
            a1 += dot(xv, w4(b1 + kb));
            a2 += dot(xv, w4(b2 + kb));
            a3 += dot(xv, w4(b3 + kb));
            a4 += dot(xv, w4(b4 + kb));
            a5 += dot(xv, w4(b5 + kb));
            a6 += dot(xv, w4(b6 + kb));
            a7 += dot(xv, w4(b7 + kb));
        }
        store(r, col, a0); store(r, col + 1u, a1); store(r, col + 2u, a2); store(r, col + 3u, a3);
        store(r, col + 4u, a4); store(r, col + 5u, a5); store(r, col + 6u, a6); store(r, col + 7u, a7);
    }
}
