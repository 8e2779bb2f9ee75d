// 1-D temporal convolution, subgroup variant (any fixed subgroup width LANES): as conv1d.wgsl (same
// params, weight layout and fusions), but each subgroup computes 8 time steps x 2 * LANES output
// channels. Lanes load the input rows of the tile's time steps and the subgroup broadcasts them, so
// each loaded input quad feeds 2 * LANES FMAs; lane l owns output channels l and LANES + l. X4
// (cin % 4 == 0): input quads in vec4 loads; W_WIDE (cin % 16 == 0): weights in 32-byte words.

const CVS_TT: u32 = 8u;
const CVS_TN: u32 = $(2 * LANES)u;
#let TM = 8
#let SLOTS = max(1, div(TM, LANES))

#include conv_io
#include subgroup_tile

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(subgroup_id) sg: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let tile = subgroup_index(wid, nwg, sg);
    let tiles_n = (p.cout + CVS_TN - 1u) / CVS_TN;
    let tiles_t = (p.t_out + CVS_TT - 1u) / CVS_TT;
    // Whole subgroups leave together: every lane takes part in the broadcasts.
    if (tile >= tiles_n * tiles_t * p.batch) { return; }
    let b = tile / (tiles_n * tiles_t);
    let rem = tile % (tiles_n * tiles_t);
    let t0 = (rem / tiles_n) * CVS_TT;
    let n0 = (rem % tiles_n) * CVS_TN;
    let c0 = n0 + lane;
    let c1 = n0 + LANES + lane;
    var a = array<vec2<f32>, 8>();
#ifdef W_WIDE
    // cin % 16 == 0: each tap's channels are whole 16-value blocks of 32-byte weight words.
    let wb = wbase(min(vec4<u32>(c0, c1, 0u, 0u), vec4<u32>(p.cout - 1u)));
    let nb16 = p.cin4 / 16u;
    for (var j = 0u; j < p.ksize; j++) {
#for S in 0..SLOTS
        let s$(S) = src_row(t0 + $(S * LANES)u + lane, j);
#endfor
        for (var cb = 0u; cb < nb16; cb++) {
            let b0 = wblock(wb.x + j * nb16 + cb);
            let b1 = wblock(wb.y + j * nb16 + cb);
            let ch = cb * 16u;
#for Q in 0..4
            a = rows8_acc0(a, Slots(
#for S in 0..SLOTS
                xload(b, s$(S), ch + $(4 * Q)u),
#endfor
            ), wquad(b0, $(Q)u), wquad(b1, $(Q)u));
#endfor
        }
    }
#else
    let w0b = min(c0, p.cout - 1u) * p.w_stride4;
    let w1b = min(c1, p.cout - 1u) * p.w_stride4;
    let nb = p.cin4 / 4u;
    for (var j = 0u; j < p.ksize; j++) {
#for S in 0..SLOTS
        let s$(S) = src_row(t0 + $(S * LANES)u + lane, j);
#endfor
        let wj = j * nb;
        for (var cb = 0u; cb < nb; cb++) {
            let xl = Slots(
#for S in 0..SLOTS
                xload(b, s$(S), cb * 4u),
#endfor
            );
            let w0 = w4(w0b + wj + cb);
            let w1 = w4(w1b + wj + cb);
            a = rows8_acc0(a, xl, w0, w1);
        }
    }
#endif
    let bb = vec2<f32>(bias_of(c0), bias_of(c1));
    for (var r = 0u; r < 8u; r++) { store_biased(b, t0 + r, c0, a[r].x + bb.x); store_biased(b, t0 + r, c1, a[r].y + bb.y); }
}
