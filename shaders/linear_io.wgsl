// Included by the linear-layer kernels (matmul, gemv): their params, the input rows x (X4: rows
// are 4-aligned, one vec4 load per 4 inputs; X8, with W_WIDE: 8-aligned, one 32-byte load per 8),
// the weight/bias/output bindings, the input loaders and the epilogue (bias, activation, residual,
// store; columns from `split` on into a second destination, so a fused Q|K|V projection writes
// K|V straight into the KV cache).

struct Params {
    m: u32, n: u32, k: u32, w_stride4: u32,
    x_offset: u32, x_stride: u32, out_offset: u32, out_stride: u32,
    // Columns split.. go to out2 (a KV cache): row r at out2_offset + (r / out2_rows) *
    // out2_bstride + (r % out2_rows) * out2_stride. split == n: no second destination.
    split: u32, out2_offset: u32, out2_stride: u32, out2_rows: u32, out2_bstride: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
#ifdef X_TEX
// With X8, for the subgroup matmuls on texture weights: the input rows copied into a texture
// first (contiguous, x_offset 0), as llvmpipe loads texels far faster than storage buffers
// (every input is read once per 16 output columns).
@group(0) @binding(1) var xt: texture_storage_2d<rgba32uint, read>;
#else
#ifdef X8
@group(0) @binding(1) var<storage, read> x: array<vec4<u64>>;
#else
#ifdef X4
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
#else
@group(0) @binding(1) var<storage, read> x: array<f32>;
#endif
#endif
#endif
#include weight_io
#ifdef SPLIT_TEX
// A split output's second destination as a texture (a KV cache in a texture, Backend::kv_cache):
// whole texels only, so the kernels store the split columns 4 at a time (gemv_wide: a lane's 8
// columns; the subgroup tiles: store_rows8_tex). Split and offsets are multiples of 16 and 4.
@group(0) @binding(5) var out_t: texture_storage_2d<rgba32uint, write>;
// Texel holding (row, col), col >= p.split.
fn out2_texel(row: u32, col: u32) -> u32 {
    return (p.out2_offset + (row / p.out2_rows) * p.out2_bstride + (row % p.out2_rows) * p.out2_stride + col - p.split) / 4u;
}
#else
#ifndef OUT_TEX
// The second destination of a split output (the launcher binds `out` again when there is none).
#ifdef RESIDUAL
@group(0) @binding(6) var<storage, read_write> out2: array<f32>;
#else
@group(0) @binding(5) var<storage, read_write> out2: array<f32>;
#endif
#endif
#endif

#ifdef X8
// Inputs k0..k0+8 of row `row` (k0 % 8 == 0) from one 32-byte word (F8: words.wgsl, included
// with W_WIDE by weight_io).
fn x8(row: u32, k0: u32) -> F8 {
#ifdef X_TEX
    let t = (p.x_offset + row * p.x_stride + k0) / 4u;
    let r = F8(bitcast<vec4<f32>>(textureLoad(xt, tex_coords(t))), bitcast<vec4<f32>>(textureLoad(xt, tex_coords(t + 1u))));
#else
    let r = f8(x[(p.x_offset + row * p.x_stride + k0) / 8u]);
#endif
    return F8(x_act(r.lo), x_act(r.hi));
}
fn x4(row: u32, k0: u32) -> vec4<f32> {
    let h = x8(row, k0 & ~7u);
    return select(h.lo, h.hi, (k0 & 4u) != 0u);
}
fn x4_tail(row: u32, k0: u32) -> vec4<f32> { return x4(row, k0); }
fn x4_any(row: u32, k0: u32) -> vec4<f32> { return x4(row, k0); }
#else
// Inputs k0..k0+4 of row `row` (a full block: k0 + 4 <= k).
#ifdef X4
fn x4(row: u32, k0: u32) -> vec4<f32> {
    var v = x[(p.x_offset + row * p.x_stride + k0) / 4u];
    v = x_act(v);
    return v;
}
fn x4_tail(row: u32, k0: u32) -> vec4<f32> { return x4(row, k0); }
fn x4_any(row: u32, k0: u32) -> vec4<f32> { return x4(row, k0); }
#else
fn x4(row: u32, k0: u32) -> vec4<f32> {
    let b = p.x_offset + row * p.x_stride + k0;
    var v = vec4<f32>(x[b], x[b + 1u], x[b + 2u], x[b + 3u]);
    v = x_act(v);
    return v;
}

// The last, partial k block: lanes past k read as zero (weights are zero-padded there).
fn x4_tail(row: u32, k0: u32) -> vec4<f32> {
    let b = p.x_offset + row * p.x_stride;
    var v = vec4<f32>(0.0);
    for (var i = 0u; i < 4u; i++) {
        if (k0 + i < p.k) { v[i] = x[b + k0 + i]; }
    }
    v = x_act(v);
    return v;
}

// Either loader, by position.
fn x4_any(row: u32, k0: u32) -> vec4<f32> {
    if (k0 + 4u <= p.k) { return x4(row, k0); }
    return x4_tail(row, k0);
}
#endif
#endif

// Weight-row bases of the 8 output columns from `col` (GEMVs), clamped to the last column:
// columns past the edge are loaded but never stored.
struct Cols8 { lo: vec4<u32>, hi: vec4<u32> }
fn cols8(col: u32) -> Cols8 {
    let c = vec4<u32>(0u, 1u, 2u, 3u);
    let last = vec4<u32>(p.n - 1u);
    return Cols8(min(vec4<u32>(col) + c, last) * p.w_stride4, min(vec4<u32>(col + 4u) + c, last) * p.w_stride4);
}

// xv against k-block kb of the four weight rows starting at `rows`.
fn dots4(xv: vec4<f32>, rows: vec4<u32>, kb: u32) -> vec4<f32> {
    return vec4<f32>(dot(xv, w4(rows.x + kb)), dot(xv, w4(rows.y + kb)), dot(xv, w4(rows.z + kb)), dot(xv, w4(rows.w + kb)));
}

#ifndef OUT_TEX
fn store8(row: u32, col: u32, lo: vec4<f32>, hi: vec4<f32>) {
#ifdef SPLIT_TEX
    // A lane's 8 columns lie all on one side of the split (split % 16 == 0).
    if (col >= p.split) {
        if (row >= p.m || col >= p.n) { return; }
        let b0 = vec4<f32>(bias_of(col), bias_of(col + 1u), bias_of(col + 2u), bias_of(col + 3u));
        let b1 = vec4<f32>(bias_of(col + 4u), bias_of(col + 5u), bias_of(col + 6u), bias_of(col + 7u));
        let t = out2_texel(row, col);
        textureStore(out_t, tex_coords(t), bitcast<vec4<u32>>(act4(lo + b0)));
        textureStore(out_t, tex_coords(t + 1u), bitcast<vec4<u32>>(act4(hi + b1)));
        return;
    }
#endif
    store(row, col, lo.x); store(row, col + 1u, lo.y); store(row, col + 2u, lo.z); store(row, col + 3u, lo.w);
    store(row, col + 4u, hi.x); store(row, col + 5u, hi.y); store(row, col + 6u, hi.z); store(row, col + 7u, hi.w);
}

// The epilogue is fixed per pipeline (BIAS, ACT_*, SPLIT defines): llvmpipe runs both sides of
// every branch under a lane mask, so run-time flags would cost every output a bias load, all the
// activations and the second destination's index math.
fn store(row: u32, col: u32, acc: f32) { store_biased(row, col, acc + bias_of(col)); }
#endif

fn act4(v: vec4<f32>) -> vec4<f32> { return vec4<f32>(act_fixed(v.x), act_fixed(v.y), act_fixed(v.z), act_fixed(v.w)); }

// Column col's bias (clamped to the last column; 0 without BIAS). The tile kernels load it once
// per column rather than once per output: each load is a lane loop on llvmpipe.
fn bias_of(col: u32) -> f32 {
#ifdef BIAS
    return bias[min(col, p.n - 1u)];
#else
    // Keeps the (unread) binding in the layout.
    _ = arrayLength(&bias);
    return 0.0;
#endif
}

#ifndef OUT_TEX
// store() of an output whose bias is already added.
fn store_biased(row: u32, col: u32, biased: f32) {
    if (row >= p.m || col >= p.n) { return; }
    var v = act_fixed(biased);
#ifdef SPLIT
#ifndef SPLIT_TEX
    if (col >= p.split) {
        out2[p.out2_offset + (row / p.out2_rows) * p.out2_bstride + (row % p.out2_rows) * p.out2_stride + col - p.split] = v;
        return;
    }
#endif
#else
    _ = arrayLength(&out2);
#endif
    let o = p.out_offset + row * p.out_stride + col;
#ifdef RESIDUAL
    v += res[o];
#endif
    out[o] = v;
}
#endif
