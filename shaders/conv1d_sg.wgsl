// 1-D temporal convolution, subgroup variant for 8-lane subgroups (llvmpipe): as conv1d.wgsl (same
// params, weight layout and fusions), but each subgroup computes 8 time steps x 16 output channels.
// Lane l loads the input row of time step l and the subgroup broadcasts it, so each loaded input
// quad feeds 16 FMAs per lane; lane l owns output channels l and l+8.

const CVS_TT: u32 = 8u;
const CVS_TN: u32 = 16u;

#include conv_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let tile = linear_id(wid, nwg, lid) / 8u;
    let tiles_n = (p.cout + CVS_TN - 1u) / CVS_TN;
    let tiles_t = (p.t_out + CVS_TT - 1u) / CVS_TT;
    // Whole subgroups leave together: every lane takes part in the broadcasts.
    if (tile >= tiles_n * tiles_t * p.batch) { return; }
    let b = tile / (tiles_n * tiles_t);
    let rem = tile % (tiles_n * tiles_t);
    let t0 = (rem / tiles_n) * CVS_TT;
    let n0 = (rem % tiles_n) * CVS_TN;
    let c0 = n0 + lane;
    let c1 = n0 + 8u + lane;
    let w0b = min(c0, p.cout - 1u) * p.w_stride4;
    let w1b = min(c1, p.cout - 1u) * p.w_stride4;
    var a0 = vec2<f32>(0.0); var a1 = vec2<f32>(0.0); var a2 = vec2<f32>(0.0); var a3 = vec2<f32>(0.0);
    var a4 = vec2<f32>(0.0); var a5 = vec2<f32>(0.0); var a6 = vec2<f32>(0.0); var a7 = vec2<f32>(0.0);
    let nb = p.cin4 / 4u;
    for (var j = 0u; j < p.ksize; j++) {
        let s = src_row(t0 + lane, j);
        let wj = j * nb;
        for (var cb = 0u; cb < nb; cb++) {
            let xl = xload(b, s, cb * 4u);
            let w0 = w4(w0b + wj + cb);
            let w1 = w4(w1b + wj + cb);
            a0 = acc2(a0, subgroupBroadcast(xl, 0u), w0, w1);
            a1 = acc2(a1, subgroupBroadcast(xl, 1u), w0, w1);
            a2 = acc2(a2, subgroupBroadcast(xl, 2u), w0, w1);
            a3 = acc2(a3, subgroupBroadcast(xl, 3u), w0, w1);
            a4 = acc2(a4, subgroupBroadcast(xl, 4u), w0, w1);
            a5 = acc2(a5, subgroupBroadcast(xl, 5u), w0, w1);
            a6 = acc2(a6, subgroupBroadcast(xl, 6u), w0, w1);
            a7 = acc2(a7, subgroupBroadcast(xl, 7u), w0, w1);
        }
    }
    store(b, t0, c0, a0.x); store(b, t0, c1, a0.y);
    store(b, t0 + 1u, c0, a1.x); store(b, t0 + 1u, c1, a1.y);
    store(b, t0 + 2u, c0, a2.x); store(b, t0 + 2u, c1, a2.y);
    store(b, t0 + 3u, c0, a3.x); store(b, t0 + 3u, c1, a3.y);
    store(b, t0 + 4u, c0, a4.x); store(b, t0 + 4u, c1, a4.y);
    store(b, t0 + 5u, c0, a5.x); store(b, t0 + 5u, c1, a5.y);
    store(b, t0 + 6u, c0, a6.x); store(b, t0 + 6u, c1, a6.y);
    store(b, t0 + 7u, c0, a7.x); store(b, t0 + 7u, c1, a7.y);
}
