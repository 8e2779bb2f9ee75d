// Included by the subgroup tile kernels (matmul_sg, matmul_sg16, conv1d_sg), for any fixed subgroup
// width LANES: a subgroup computes TM rows x 2 * LANES output columns (the including kernel sets
// `#let TM` (8 or 16) and `#let SLOTS = max(1, div(TM, LANES))`). Lane l owns columns l and
// LANES + l, and keeps their accumulators for the TM rows, in blocks of 8 (a0, a1: 2 * TM floats
// per lane whatever the width). The tile's input rows are loaded one per lane, in SLOTS slots
// (row s * LANES + l in slot s), and each input quad is broadcast to every lane.

#include lanes

// The tile's input quads of one k-step: slot s on lane l holds row s * LANES + l.
alias Slots = array<vec4<f32>, $(SLOTS)>;

// The input row of slot s on this lane, clamped to the last row (rows past the edge are loaded but
// never stored).
fn slot_row(m0: u32, s: u32, lane: u32, rows: u32) -> u32 { return min(m0 + s * LANES + lane, rows - 1u); }

// a + (x.w0, x.w1): one input quad against two weight quads.
fn acc2(a: vec2<f32>, x: vec4<f32>, w0: vec4<f32>, w1: vec4<f32>) -> vec2<f32> {
    return a + vec2<f32>(dot(x, w0), dot(x, w1));
}

// rows8_accB: adds rows 8B..8B + 7 of the tile's input quads x against the lane's two weight quads.
#for B in 0..TM / 8
fn rows8_acc$(B)(a: array<vec2<f32>, 8>, x: Slots, w0: vec4<f32>, w1: vec4<f32>) -> array<vec2<f32>, 8> {
    return array<vec2<f32>, 8>(
#for R in 8 * B..8 * B + 8
        acc2(a[$(R - 8 * B)], subgroupBroadcast(x[$(div(R, LANES))], $(R % LANES)u), w0, w1),
#endfor
    );
}
#endfor

#ifdef OUT_TEX | SPLIT_TEX
// Columns n0..n0 + 2 * LANES of one row (lane l holds column n0 + l in v.x and n0 + LANES + l in
// v.y) as the LANES / 2 texels they make, texel l % (LANES / 2) on lane l. Constant-lane broadcasts
// and selects only: llvmpipe turns those into register permutes and blends, a shuffle by a per-lane
// index into a loop over the lanes.
fn row_texel(v: vec2<f32>, lane: u32) -> vec4<f32> {
    let t = lane % $(LANES / 2)u;
    var r = vec4<f32>(0.0);
#for T in 0..LANES / 2
#if 4 * T < LANES
    r = select(r, vec4<f32>(subgroupBroadcast(v.x, $(4 * T)u), subgroupBroadcast(v.x, $(4 * T + 1)u), subgroupBroadcast(v.x, $(4 * T + 2)u), subgroupBroadcast(v.x, $(4 * T + 3)u)), t == $(T)u);
#else
    r = select(r, vec4<f32>(subgroupBroadcast(v.y, $(4 * T - LANES)u), subgroupBroadcast(v.y, $(4 * T - LANES + 1)u), subgroupBroadcast(v.y, $(4 * T - LANES + 2)u), subgroupBroadcast(v.y, $(4 * T - LANES + 3)u)), t == $(T)u);
#endif
#endfor
    return r;
}

// Whether the tile at column n0 goes to that texture: always for OUT_TEX; with SPLIT_TEX the
// tiles past the split (a tile lies all on one side: split % (2 * LANES) == 0).
fn tile_to_texture(n0: u32) -> bool {
#ifdef OUT_TEX
    return true;
#else
    return n0 >= p.split;
#endif
}

// The texel of row `row` that starts at column n0 (n0 % 4 == 0): in the input texture, rows of
// p.n contiguous from texel 0 (OUT_TEX, gpu/fuse.rs); in a split output's texture (SPLIT_TEX).
fn tile_texel(row: u32, n0: u32) -> u32 {
#ifdef OUT_TEX
    return (row * p.n + n0) / 4u;
#else
    return out2_texel(row, n0);
#endif
}

// Eight rows m0.. of a tile (accumulators a, bias bb) into that texture (n % (2 * LANES) == 0):
// the first LANES / 2 lanes store row r's texels, the others row r + 1's.
fn store_rows8_tex(a: array<vec2<f32>, 8>, m0: u32, n0: u32, bb: vec2<f32>, lane: u32) {
    for (var r = 0u; r < 8u; r += 2u) {
        let t0 = row_texel(vec2<f32>(act_fixed(a[r].x + bb.x), act_fixed(a[r].y + bb.y)), lane);
        let t1 = row_texel(vec2<f32>(act_fixed(a[r + 1u].x + bb.x), act_fixed(a[r + 1u].y + bb.y)), lane);
        let half = $(LANES / 2)u;
        let row = m0 + r + lane / half;
        if (row < p.m) { textureStore(out_t, tex_coords(tile_texel(row, n0) + lane % half), bitcast<vec4<u32>>(select(t0, t1, lane >= half))); }
    }
}
#endif
