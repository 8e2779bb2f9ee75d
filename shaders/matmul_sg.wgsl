// Linear layer, subgroup variant (any fixed subgroup width LANES): each subgroup computes an 8-row x
// 2 * LANES-column output tile, or with TM16 a 16-row one (each weight quad a lane loads then feeds
// 32 FMAs: 1.3x the 8-row tile at 77 and 512 rows on llvmpipe at 8 lanes). Each lane loads input
// rows of the tile (one vec4 per k-block; with fewer than TM lanes, several) and the subgroup
// broadcasts them, so each loaded input value feeds 2 * LANES FMAs; each lane owns output columns
// l and LANES + l and streams their weight rows. Storage loads are per-lane scalar loops on
// llvmpipe, so loads, not FMAs, set the speed. Same params and variants as matmul.wgsl.

#ifdef TM16
#let TM = 16
#else
#let TM = 8
#endif
const MMS_TM: u32 = $(TM)u;
const MMS_TN: u32 = $(2 * LANES)u;
#let SLOTS = max(1, div(TM, LANES))

#include linear_io
#include subgroup_tile

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(subgroup_id) sg: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let tile = subgroup_index(wid, nwg, sg);
    let tiles_n = (p.n + MMS_TN - 1u) / MMS_TN;
    let tiles_m = (p.m + MMS_TM - 1u) / MMS_TM;
    // Whole subgroups leave together: every lane must stay for the broadcasts.
    if (tile >= tiles_n * tiles_m) { return; }
    let m0 = (tile / tiles_n) * MMS_TM;
    let n0 = (tile % tiles_n) * MMS_TN;
    let c0 = n0 + lane;
    let c1 = n0 + LANES + lane;
    var a0 = array<vec2<f32>, 8>();
#ifdef TM16
    var a1 = array<vec2<f32>, 8>();
#endif
#ifdef W_WIDE
    // 16 inputs per step from one 32-byte-word block per column (k % 16 == 0, X4).
    let wb = wbase(min(vec4<u32>(c0, c1, 0u, 0u), vec4<u32>(p.n - 1u)));
    for (var kw = 0u; kw < p.k / 16u; kw++) {
        let b0 = wblock(wb.x + kw * W_BLOCK_STEP);
        let b1 = wblock(wb.y + kw * W_BLOCK_STEP);
        let k0 = kw * 16u;
        // Unrolled: wquad takes a constant quad.
#ifdef X8
#for H in 0..2
#for S in 0..SLOTS
        let x$(H)_$(S) = x8(slot_row(m0, $(S)u, lane, p.m), k0 + $(8 * H)u);
#endfor
        {
            let w0 = wquad(b0, $(2 * H)u); let w1 = wquad(b1, $(2 * H)u);
            let xs = Slots(
#for S in 0..SLOTS
                x$(H)_$(S).lo,
#endfor
            );
            a0 = rows8_acc0(a0, xs, w0, w1);
#ifdef TM16
            a1 = rows8_acc1(a1, xs, w0, w1);
#endif
        }
        {
            let w0 = wquad(b0, $(2 * H + 1)u); let w1 = wquad(b1, $(2 * H + 1)u);
            let xs = Slots(
#for S in 0..SLOTS
                x$(H)_$(S).hi,
#endfor
            );
            a0 = rows8_acc0(a0, xs, w0, w1);
#ifdef TM16
            a1 = rows8_acc1(a1, xs, w0, w1);
#endif
        }
#endfor
#else
#for Q in 0..4
        {
            let w0 = wquad(b0, $(Q)u); let w1 = wquad(b1, $(Q)u);
            let xs = Slots(
#for S in 0..SLOTS
                x4(slot_row(m0, $(S)u, lane, p.m), k0 + $(4 * Q)u),
#endfor
            );
            a0 = rows8_acc0(a0, xs, w0, w1);
#ifdef TM16
            a1 = rows8_acc1(a1, xs, w0, w1);
#endif
        }
#endfor
#endif
    }
#else
    let w0b = min(c0, p.n - 1u) * p.w_stride4;
    let w1b = min(c1, p.n - 1u) * p.w_stride4;
    let kb_n = (p.k + 3u) / 4u;
    for (var kb = 0u; kb < kb_n; kb++) {
        let xs = Slots(
#for S in 0..SLOTS
            x4_any(slot_row(m0, $(S)u, lane, p.m), kb * 4u),
#endfor
        );
        let w0 = w4(w0b + kb);
        let w1 = w4(w1b + kb);
        a0 = rows8_acc0(a0, xs, w0, w1);
#ifdef TM16
        a1 = rows8_acc1(a1, xs, w0, w1);
#endif
    }
#endif
    let bb = vec2<f32>(bias_of(c0), bias_of(c1));
#ifdef OUT_TEX | SPLIT_TEX
    if (tile_to_texture(n0)) {
        store_rows8_tex(a0, m0, n0, bb, lane);
#ifdef TM16
        store_rows8_tex(a1, m0 + 8u, n0, bb, lane);
#endif
        return;
    }
#endif
#ifndef OUT_TEX
    for (var r = 0u; r < 8u; r++) {
        store_biased(m0 + r, c0, a0[r].x + bb.x); store_biased(m0 + r, c1, a0[r].y + bb.y);
#ifdef TM16
        store_biased(m0 + 8u + r, c0, a1[r].x + bb.x); store_biased(m0 + 8u + r, c1, a1[r].y + bb.y);
#endif
    }
#endif
}
