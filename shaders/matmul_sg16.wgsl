// Linear layer, subgroup variant for 8-lane subgroups (llvmpipe) and many rows: as matmul_sg.wgsl
// with 16-row x 16-column tiles. Lanes load input rows l and l+8, so each weight quad a lane loads
// feeds 32 FMAs (1.3x matmul_sg at 77 and 512 rows on llvmpipe). Same params and variants as
// matmul.wgsl.

const MMS16_TM: u32 = 16u;
const MMS16_TN: u32 = 16u;

#include linear_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let tile = linear_id(wid, nwg, lid) / 8u;
    let tiles_n = (p.n + MMS16_TN - 1u) / MMS16_TN;
    let tiles_m = (p.m + MMS16_TM - 1u) / MMS16_TM;
    // Whole subgroups leave together: every lane must stay for the broadcasts.
    if (tile >= tiles_n * tiles_m) { return; }
    let m0 = (tile / tiles_n) * MMS16_TM;
    let n0 = (tile % tiles_n) * MMS16_TN;
    let xr = min(m0 + lane, p.m - 1u);
    let xr2 = min(m0 + 8u + lane, p.m - 1u);
    let c0 = n0 + lane;
    let c1 = n0 + 8u + lane;
    let w0b = min(c0, p.n - 1u) * p.w_stride4;
    let w1b = min(c1, p.n - 1u) * p.w_stride4;
    var a0 = vec2<f32>(0.0);
    var a1 = vec2<f32>(0.0);
    var a2 = vec2<f32>(0.0);
    var a3 = vec2<f32>(0.0);
    var a4 = vec2<f32>(0.0);
    var a5 = vec2<f32>(0.0);
    var a6 = vec2<f32>(0.0);
    var a7 = vec2<f32>(0.0);
    var a8 = vec2<f32>(0.0);
    var a9 = vec2<f32>(0.0);
    var a10 = vec2<f32>(0.0);
    var a11 = vec2<f32>(0.0);
    var a12 = vec2<f32>(0.0);
    var a13 = vec2<f32>(0.0);
    var a14 = vec2<f32>(0.0);
    var a15 = vec2<f32>(0.0);
    let kb_n = (p.k + 3u) / 4u;
    for (var kb = 0u; kb < kb_n; kb++) {
        let xl = x4_any(xr, kb * 4u);
        let xh = x4_any(xr2, kb * 4u);
        let w0 = w4(w0b + kb);
        let w1 = w4(w1b + kb);
        a0 = acc2(a0, subgroupBroadcast(xl, 0u), w0, w1);
        a1 = acc2(a1, subgroupBroadcast(xl, 1u), w0, w1);
        a2 = acc2(a2, subgroupBroadcast(xl, 2u), w0, w1);
        a3 = acc2(a3, subgroupBroadcast(xl, 3u), w0, w1);
        a4 = acc2(a4, subgroupBroadcast(xl, 4u), w0, w1);
        a5 = acc2(a5, subgroupBroadcast(xl, 5u), w0, w1);
        a6 = acc2(a6, subgroupBroadcast(xl, 6u), w0, w1);
        a7 = acc2(a7, subgroupBroadcast(xl, 7u), w0, w1);
        a8 = acc2(a8, subgroupBroadcast(xh, 0u), w0, w1);
        a9 = acc2(a9, subgroupBroadcast(xh, 1u), w0, w1);
        a10 = acc2(a10, subgroupBroadcast(xh, 2u), w0, w1);
        a11 = acc2(a11, subgroupBroadcast(xh, 3u), w0, w1);
        a12 = acc2(a12, subgroupBroadcast(xh, 4u), w0, w1);
        a13 = acc2(a13, subgroupBroadcast(xh, 5u), w0, w1);
        a14 = acc2(a14, subgroupBroadcast(xh, 6u), w0, w1);
        a15 = acc2(a15, subgroupBroadcast(xh, 7u), w0, w1);
    }
    store(m0 + 0u, c0, a0.x); store(m0 + 0u, c1, a0.y);
    store(m0 + 1u, c0, a1.x); store(m0 + 1u, c1, a1.y);
    store(m0 + 2u, c0, a2.x); store(m0 + 2u, c1, a2.y);
    store(m0 + 3u, c0, a3.x); store(m0 + 3u, c1, a3.y);
    store(m0 + 4u, c0, a4.x); store(m0 + 4u, c1, a4.y);
    store(m0 + 5u, c0, a5.x); store(m0 + 5u, c1, a5.y);
    store(m0 + 6u, c0, a6.x); store(m0 + 6u, c1, a6.y);
    store(m0 + 7u, c0, a7.x); store(m0 + 7u, c1, a7.y);
    store(m0 + 8u, c0, a8.x); store(m0 + 8u, c1, a8.y);
    store(m0 + 9u, c0, a9.x); store(m0 + 9u, c1, a9.y);
    store(m0 + 10u, c0, a10.x); store(m0 + 10u, c1, a10.y);
    store(m0 + 11u, c0, a11.x); store(m0 + 11u, c1, a11.y);
    store(m0 + 12u, c0, a12.x); store(m0 + 12u, c1, a12.y);
    store(m0 + 13u, c0, a13.x); store(m0 + 13u, c1, a13.y);
    store(m0 + 14u, c0, a14.x); store(m0 + 14u, c1, a14.y);
    store(m0 + 15u, c0, a15.x); store(m0 + 15u, c1, a15.y);
}
