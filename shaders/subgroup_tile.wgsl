// Included by the 8-lane subgroup tile kernels (matmul_sg, matmul_sg16, conv1d_sg): one lane's
// accumulators for 8 tile rows x its 2 output columns, and the broadcast step that feeds them.

// a + (x.w0, x.w1): one input quad against two weight quads.
fn acc2(a: vec2<f32>, x: vec4<f32>, w0: vec4<f32>, w1: vec4<f32>) -> vec2<f32> {
    return a + vec2<f32>(dot(x, w0), dot(x, w1));
}

// Adds row r's input quad (held by lane r of `xl`) against the lane's two weight quads, r = 0..7.
fn rows8_acc(a: array<vec2<f32>, 8>, xl: vec4<f32>, w0: vec4<f32>, w1: vec4<f32>)
    -> array<vec2<f32>, 8> {
    return array<vec2<f32>, 8>(acc2(a[0], subgroupBroadcast(xl, 0u), w0, w1), acc2(a[1], subgroupBroadcast(xl, 1u), w0, w1),
        acc2(a[2], subgroupBroadcast(xl, 2u), w0, w1), acc2(a[3], subgroupBroadcast(xl, 3u), w0, w1),
        acc2(a[4], subgroupBroadcast(xl, 4u), w0, w1), acc2(a[5], subgroupBroadcast(xl, 5u), w0, w1),
        acc2(a[6], subgroupBroadcast(xl, 6u), w0, w1), acc2(a[7], subgroupBroadcast(xl, 7u), w0, w1));
}

#ifdef OUT_TEX | SPLIT_TEX
// Columns n0..n0+16 of one row (lane l holds columns n0 + l in v.x and n0 + 8 + l in v.y) as
// the four texels they make, texel l % 4 on lane l. Constant-lane broadcasts and selects only:
// llvmpipe turns those into register permutes and blends, a shuffle by a per-lane index into a
// loop over the lanes.
fn row_texel(v: vec2<f32>, lane: u32) -> vec4<f32> {
    let a = vec4<f32>(subgroupBroadcast(v.x, 0u), subgroupBroadcast(v.x, 1u), subgroupBroadcast(v.x, 2u), subgroupBroadcast(v.x, 3u));
    let b = vec4<f32>(subgroupBroadcast(v.x, 4u), subgroupBroadcast(v.x, 5u), subgroupBroadcast(v.x, 6u), subgroupBroadcast(v.x, 7u));
    let c = vec4<f32>(subgroupBroadcast(v.y, 0u), subgroupBroadcast(v.y, 1u), subgroupBroadcast(v.y, 2u), subgroupBroadcast(v.y, 3u));
    let d = vec4<f32>(subgroupBroadcast(v.y, 4u), subgroupBroadcast(v.y, 5u), subgroupBroadcast(v.y, 6u), subgroupBroadcast(v.y, 7u));
    let odd = (lane & 1u) != 0u;
    return select(select(a, b, odd), select(c, d, odd), (lane & 2u) != 0u);
}

// Whether the tile at column n0 goes to that texture: always for OUT_TEX; with SPLIT_TEX the
// tiles past the split (a tile lies all on one side: split % 16 == 0).
fn tile_to_texture(n0: u32) -> bool {
#ifdef OUT_TEX
    return true;
#else
    return n0 >= p.split;
#endif
}

// The texel of row `row` that starts at column n0 (n0 % 16 == 0): in the input texture, rows of
// p.n contiguous from texel 0 (OUT_TEX, gpu/fuse.rs); in a split output's texture (SPLIT_TEX).
fn tile_texel(row: u32, n0: u32) -> u32 {
#ifdef OUT_TEX
    return (row * p.n + n0) / 4u;
#else
    return out2_texel(row, n0);
#endif
}

// Eight rows m0.. of a 16-column tile (accumulators a, bias bb) into that texture (n % 16 == 0):
// lanes 0-3 store row r's four texels, lanes 4-7 row r + 1's.
fn store_rows8_tex(a: array<vec2<f32>, 8>, m0: u32, n0: u32, bb: vec2<f32>, lane: u32) {
    for (var r = 0u; r < 8u; r += 2u) {
        let t0 = row_texel(vec2<f32>(act_fixed(a[r].x + bb.x), act_fixed(a[r].y + bb.y)), lane);
        let t1 = row_texel(vec2<f32>(act_fixed(a[r + 1u].x + bb.x), act_fixed(a[r + 1u].y + bb.y)), lane);
        let row = m0 + r + lane / 4u;
        if (row < p.m) { textureStore(out_t, tex_coords(tile_texel(row, n0) + (lane & 3u)), bitcast<vec4<u32>>(select(t0, t1, lane >= 4u))); }
    }
}
#endif
