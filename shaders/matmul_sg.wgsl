// Linear layer, subgroup variant for 8-lane subgroups (llvmpipe): each subgroup computes an 8-row x
// 16-column output tile. Lane l loads input row l of the tile (one vec4 per k-block) and the
// subgroup broadcasts it to every lane, so each loaded input value feeds 16 FMAs per lane; each
// lane owns output columns l and l+8 and streams their weight rows. Storage loads are per-lane
// scalar loops on llvmpipe, so loads, not FMAs, set the speed. Same params and variants as matmul.wgsl.

const MMS_TM: u32 = 8u;
const MMS_TN: u32 = 16u;

#include linear_io
#include subgroup_tile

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
    var a = array<vec2<f32>, 8>();
#ifdef W_WIDE
    // 16 inputs per step from one 32-byte-word block per column (k % 16 == 0, X4).
    let wb = wbase(min(vec4<u32>(c0, c1, 0u, 0u), vec4<u32>(p.n - 1u)));
    for (var kw = 0u; kw < p.k / 16u; kw++) {
        let b0 = wblock(wb.x + kw * W_BLOCK_STEP);
        let b1 = wblock(wb.y + kw * W_BLOCK_STEP);
        let k0 = kw * 16u;
#ifdef X8
        let xa = x8(xr, k0);
        a = rows8_acc(a, xa.lo, wquad(b0, 0u), wquad(b1, 0u));
        a = rows8_acc(a, xa.hi, wquad(b0, 1u), wquad(b1, 1u));
        let xb = x8(xr, k0 + 8u);
        a = rows8_acc(a, xb.lo, wquad(b0, 2u), wquad(b1, 2u));
        a = rows8_acc(a, xb.hi, wquad(b0, 3u), wquad(b1, 3u));
#else
        a = rows8_acc(a, x4(xr, k0), wquad(b0, 0u), wquad(b1, 0u));
        a = rows8_acc(a, x4(xr, k0 + 4u), wquad(b0, 1u), wquad(b1, 1u));
        a = rows8_acc(a, x4(xr, k0 + 8u), wquad(b0, 2u), wquad(b1, 2u));
        a = rows8_acc(a, x4(xr, k0 + 12u), wquad(b0, 3u), wquad(b1, 3u));
#endif
    }
#else
    let w0b = min(c0, p.n - 1u) * p.w_stride4;
    let w1b = min(c1, p.n - 1u) * p.w_stride4;
    let kb_n = (p.k + 3u) / 4u;
    for (var kb = 0u; kb < kb_n; kb++) {
        let xl = x4_any(xr, kb * 4u);
        let w0 = w4(w0b + kb);
        let w1 = w4(w1b + kb);
        a = rows8_acc(a, xl, w0, w1);
    }
#endif
    let bb = vec2<f32>(bias_of(c0), bias_of(c1));
#ifdef OUT_TEX | SPLIT_TEX
    if (tile_to_texture(n0)) {
        store_rows8_tex(a, m0, n0, bb, lane);
        return;
    }
#endif
#ifndef OUT_TEX
    for (var r = 0u; r < 8u; r++) { store_biased(m0 + r, c0, a[r].x + bb.x); store_biased(m0 + r, c1, a[r].y + bb.y); }
#endif
}
