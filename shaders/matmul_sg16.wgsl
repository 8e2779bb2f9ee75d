// Linear layer, subgroup variant for 8-lane subgroups (llvmpipe) and many rows: as matmul_sg.wgsl
// with 16-row x 16-column tiles. Lanes load input rows l and l+8, so each weight quad a lane loads
// feeds 32 FMAs (1.3x matmul_sg at 77 and 512 rows on llvmpipe). Same params and variants as
// matmul.wgsl.

const MMS16_TM: u32 = 16u;
const MMS16_TN: u32 = 16u;

#include linear_io
#include subgroup_tile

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
    var a = array<vec2<f32>, 8>();
    var ah = array<vec2<f32>, 8>();
#ifdef W_WIDE
    // 16 inputs per step from one 32-byte-word block per column (k % 16 == 0, X4).
    let wb = wbase(min(vec4<u32>(c0, c1, 0u, 0u), vec4<u32>(p.n - 1u)));
    for (var kw = 0u; kw < p.k / 16u; kw++) {
        let b0 = wblock(wb.x + kw * W_BLOCK_STEP);
        let b1 = wblock(wb.y + kw * W_BLOCK_STEP);
        let k0 = kw * 16u;
        // Unrolled: wquad takes a constant quad.
#ifdef X8
        {
            let xl = x8(xr, k0);
            let xh = x8(xr2, k0);
            { let w0 = wquad(b0, 0u); let w1 = wquad(b1, 0u); a = rows8_acc(a, xl.lo, w0, w1); ah = rows8_acc(ah, xh.lo, w0, w1); }
            { let w0 = wquad(b0, 1u); let w1 = wquad(b1, 1u); a = rows8_acc(a, xl.hi, w0, w1); ah = rows8_acc(ah, xh.hi, w0, w1); }
        }
        {
            let xl = x8(xr, k0 + 8u);
            let xh = x8(xr2, k0 + 8u);
            { let w0 = wquad(b0, 2u); let w1 = wquad(b1, 2u); a = rows8_acc(a, xl.lo, w0, w1); ah = rows8_acc(ah, xh.lo, w0, w1); }
            { let w0 = wquad(b0, 3u); let w1 = wquad(b1, 3u); a = rows8_acc(a, xl.hi, w0, w1); ah = rows8_acc(ah, xh.hi, w0, w1); }
        }
#else
        { let w0 = wquad(b0, 0u); let w1 = wquad(b1, 0u); a = rows8_acc(a, x4(xr, k0), w0, w1); ah = rows8_acc(ah, x4(xr2, k0), w0, w1); }
        { let w0 = wquad(b0, 1u); let w1 = wquad(b1, 1u); a = rows8_acc(a, x4(xr, k0 + 4u), w0, w1); ah = rows8_acc(ah, x4(xr2, k0 + 4u), w0, w1); }
        { let w0 = wquad(b0, 2u); let w1 = wquad(b1, 2u); a = rows8_acc(a, x4(xr, k0 + 8u), w0, w1); ah = rows8_acc(ah, x4(xr2, k0 + 8u), w0, w1); }
        { let w0 = wquad(b0, 3u); let w1 = wquad(b1, 3u); a = rows8_acc(a, x4(xr, k0 + 12u), w0, w1); ah = rows8_acc(ah, x4(xr2, k0 + 12u), w0, w1); }
#endif
    }
#else
    let w0b = min(c0, p.n - 1u) * p.w_stride4;
    let w1b = min(c1, p.n - 1u) * p.w_stride4;
    let kb_n = (p.k + 3u) / 4u;
    for (var kb = 0u; kb < kb_n; kb++) {
        let xl = x4_any(xr, kb * 4u);
        let xh = x4_any(xr2, kb * 4u);
        let w0 = w4(w0b + kb);
        let w1 = w4(w1b + kb);
        a = rows8_acc(a, xl, w0, w1);
        ah = rows8_acc(ah, xh, w0, w1);
    }
#endif
    let bb = vec2<f32>(bias_of(c0), bias_of(c1));
#ifdef OUT_TEX | SPLIT_TEX
    if (tile_to_texture(n0)) {
        store_rows8_tex(a, m0, n0, bb, lane);
        store_rows8_tex(ah, m0 + 8u, n0, bb, lane);
        return;
    }
#endif
#ifndef OUT_TEX
    for (var r = 0u; r < 8u; r++) {
        store_biased(m0 + r, c0, a[r].x + bb.x); store_biased(m0 + r, c1, a[r].y + bb.y);
        store_biased(m0 + 8u + r, c0, ah[r].x + bb.x); store_biased(m0 + 8u + r, c1, ah[r].y + bb.y);
    }
#endif
}
