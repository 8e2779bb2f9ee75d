// 1-D temporal convolution, subgroup variant for 8-lane subgroups (llvmpipe): as conv1d.wgsl (same
// params, weight layout and fusions), but each subgroup computes 8 time steps x 16 output channels.
// Lane l loads the input row of time step l and the subgroup broadcasts it, so each loaded input
// quad feeds 16 FMAs per lane; lane l owns output channels l and l+8. X4 (cin % 4 == 0): input
// quads in vec4 loads; W_WIDE (cin % 16 == 0): weights in 32-byte words.

const CVS_TT: u32 = 8u;
const CVS_TN: u32 = 16u;

#include conv_io
#include subgroup_tile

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
    var a = array<vec2<f32>, 8>();
#ifdef W_WIDE
    // cin % 16 == 0: each tap's channels are whole 16-value blocks of 32-byte weight words.
    let wb = wbase(min(vec4<u32>(c0, c1, 0u, 0u), vec4<u32>(p.cout - 1u)));
    let nb16 = p.cin4 / 16u;
    for (var j = 0u; j < p.ksize; j++) {
        let s = src_row(t0 + lane, j);
        for (var cb = 0u; cb < nb16; cb++) {
            let b0 = wblock(wb.x + j * nb16 + cb);
            let b1 = wblock(wb.y + j * nb16 + cb);
            let ch = cb * 16u;
            a = rows8_acc(a, xload(b, s, ch), wquad(b0, 0u), wquad(b1, 0u));
            a = rows8_acc(a, xload(b, s, ch + 4u), wquad(b0, 1u), wquad(b1, 1u));
            a = rows8_acc(a, xload(b, s, ch + 8u), wquad(b0, 2u), wquad(b1, 2u));
            a = rows8_acc(a, xload(b, s, ch + 12u), wquad(b0, 3u), wquad(b1, 3u));
        }
    }
#else
    let w0b = min(c0, p.cout - 1u) * p.w_stride4;
    let w1b = min(c1, p.cout - 1u) * p.w_stride4;
    let nb = p.cin4 / 4u;
    for (var j = 0u; j < p.ksize; j++) {
        let s = src_row(t0 + lane, j);
        let wj = j * nb;
        for (var cb = 0u; cb < nb; cb++) {
            let xl = xload(b, s, cb * 4u);
            let w0 = w4(w0b + wj + cb);
            let w1 = w4(w1b + wj + cb);
            a = rows8_acc(a, xl, w0, w1);
        }
    }
#endif
    let bb = vec2<f32>(bias_of(c0), bias_of(c1));
    for (var r = 0u; r < 8u; r++) { store_biased(b, t0 + r, c0, a[r].x + bb.x); store_biased(b, t0 + r, c1, a[r].y + bb.y); }
}
