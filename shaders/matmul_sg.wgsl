// Linear layer, subgroup variant for 8-lane subgroups (llvmpipe): each subgroup computes an 8-row x
// 16-column output tile. Lane l loads input row l of the tile (one vec4 per k-block) and the
// subgroup broadcasts it to every lane, so each loaded input value feeds 16 FMAs per lane; each
// lane owns output columns l and l+8 and streams their weight rows. Storage loads are per-lane
// scalar loops on llvmpipe, so loads, not FMAs, set the speed. Same params and variants as matmul.wgsl.

const MMS_TM: u32 = 8u;
const MMS_TN: u32 = 16u;

#include linear_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let tile = linear_id(wid, nwg, lid) / 8u;
    let tiles_n = (p.n + MMS_TN - 1u) / MMS_TN;
    let tiles_m = (p.m + MMS_TM - 1u) / MMS_TM;
    // Whole subgroups leave together: every lane must stay for the broadcasts.
    if (tile >= tiles_n * tiles_m) { return; }
    let m0 = (tile / tiles_n) * MMS_TM;
    let n0 = (tile % tiles_n) * MMS_TN;
    let xr = min(m0 + lane, p.m - 1u);
    let c0 = n0 + lane;
    let c1 = n0 + 8u + lane;
    let w0b = min(c0, p.n - 1u) * p.w_stride4;
    let w1b = min(c1, p.n - 1u) * p.w_stride4;
    var a0 = vec2<f32>(0.0); var a1 = vec2<f32>(0.0); var a2 = vec2<f32>(0.0); var a3 = vec2<f32>(0.0);
    var a4 = vec2<f32>(0.0); var a5 = vec2<f32>(0.0); var a6 = vec2<f32>(0.0); var a7 = vec2<f32>(0.0);
    let kb_n = (p.k + 3u) / 4u;
    for (var kb = 0u; kb < kb_n; kb++) {
        let xl = x4_any(xr, kb * 4u);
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
    }
    store(m0, c0, a0.x); store(m0, c1, a0.y);
    store(m0 + 1u, c0, a1.x); store(m0 + 1u, c1, a1.y);
    store(m0 + 2u, c0, a2.x); store(m0 + 2u, c1, a2.y);
    store(m0 + 3u, c0, a3.x); store(m0 + 3u, c1, a3.y);
    store(m0 + 4u, c0, a4.x); store(m0 + 4u, c1, a4.y);
    store(m0 + 5u, c0, a5.x); store(m0 + 5u, c1, a5.y);
    store(m0 + 6u, c0, a6.x); store(m0 + 6u, c1, a6.y);
    store(m0 + 7u, c0, a7.x); store(m0 + 7u, c1, a7.y);
}
