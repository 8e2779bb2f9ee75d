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
    let b0 = min(col, p.n - 1u) * p.w_stride4;
    let b1 = min(col + 1u, p.n - 1u) * p.w_stride4;
    let b2 = min(col + 2u, p.n - 1u) * p.w_stride4;
    let b3 = min(col + 3u, p.n - 1u) * p.w_stride4;
    let b4 = min(col + 4u, p.n - 1u) * p.w_stride4;
    let b5 = min(col + 5u, p.n - 1u) * p.w_stride4;
    let b6 = min(col + 6u, p.n - 1u) * p.w_stride4;
    let b7 = min(col + 7u, p.n - 1u) * p.w_stride4;
    let kb_n = (p.k + 3u) / 4u;
    let chunks = kb_n / 8u;
    for (var r = 0u; r < p.m; r++) {
        var a0 = 0.0; var a1 = 0.0; var a2 = 0.0; var a3 = 0.0;
        var a4 = 0.0; var a5 = 0.0; var a6 = 0.0; var a7 = 0.0;
        for (var ch = 0u; ch < chunks; ch++) {
            let xl = x4_any(r, (ch * 8u + lane) * 4u);
            // Unrolled: subgroupBroadcast takes a constant lane.
            {
                let xv = subgroupBroadcast(xl, 0u);
                let kb = ch * 8u + 0u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
            {
                let xv = subgroupBroadcast(xl, 1u);
                let kb = ch * 8u + 1u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
            {
                let xv = subgroupBroadcast(xl, 2u);
                let kb = ch * 8u + 2u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
            {
                let xv = subgroupBroadcast(xl, 3u);
                let kb = ch * 8u + 3u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
            {
                let xv = subgroupBroadcast(xl, 4u);
                let kb = ch * 8u + 4u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
            {
                let xv = subgroupBroadcast(xl, 5u);
                let kb = ch * 8u + 5u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
            {
                let xv = subgroupBroadcast(xl, 6u);
                let kb = ch * 8u + 6u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
            {
                let xv = subgroupBroadcast(xl, 7u);
                let kb = ch * 8u + 7u;
                a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
                a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
                a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
                a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
            }
        }
        // The last, partial chunk: per-lane loads.
        for (var kb = chunks * 8u; kb < kb_n; kb++) {
            let xv = x4_any(r, kb * 4u);
            a0 += dot(xv, w4(b0 + kb)); a1 += dot(xv, w4(b1 + kb));
            a2 += dot(xv, w4(b2 + kb)); a3 += dot(xv, w4(b3 + kb));
            a4 += dot(xv, w4(b4 + kb)); a5 += dot(xv, w4(b5 + kb));
            a6 += dot(xv, w4(b6 + kb)); a7 += dot(xv, w4(b7 + kb));
        }
        store(r, col, a0); store(r, col + 1u, a1); store(r, col + 2u, a2); store(r, col + 3u, a3);
        store(r, col + 4u, a4); store(r, col + 5u, a5); store(r, col + 6u, a6); store(r, col + 7u, a7);
    }
}
