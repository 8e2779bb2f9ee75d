// Included by the kernels that read a weight matrix (matmul, gemv, conv1d): the weight binding
// (f32 rows, or W_F16: f16 pairs packed in u32, read as u64 words with W_U64; W_WIDE: 32-byte
// words of either), the bias, and the output with an optional fused residual (RESIDUAL).
// Bindings 2..5; the including kernel declares its params and input (linear_io also the split
// output's binding after these).

#ifdef W_WIDE
// 32-byte words (vec4<u64>: 16 halves or 8 floats), for gemv_wide and the subgroup matmuls: llvmpipe
// runs a storage load as a loop over the lanes whose per-lane overhead dwarfs the bytes moved, so
// the widest word is the cheapest per byte. Kernels read 16-value blocks (row strides are a multiple
// of 16) and unpack them a quad at a time. unpack2x16float becomes one vector conversion per 8
// lanes on llvmpipe's 256-bit path, cheaper here than half2's integer ops.
fn h4(v: u64) -> vec4<f32> { return vec4<f32>(unpack2x16float(u32(v & 0xfffffffflu)), unpack2x16float(u32(v >> 32u))); }
#include words
#ifdef W_TEX
// The same bytes in an rgba32uint texture (GpuWeight's texture store: interleaved matrices, or
// row-major conv weights): 16-byte texels in order, W_TEX_ROW to a texture row, bound as a
// read-only storage texture. llvmpipe loads a texel with one straight-line load per lane, where a
// storage-buffer load is a loop over the lanes with a branch per lane and component; a sampled
// texture's textureLoad goes through its mip-level code and streams half as fast.
@group(0) @binding(2) var w: texture_storage_2d<rgba32uint, read>;
fn texel(i: u32) -> vec4<u32> { return textureLoad(w, tex_coords(i)); }
// Halves 0..3 (hi = false) or 4..7 of a texel.
fn th4(v: vec4<u32>, hi: bool) -> vec4<f32> { let u = select(v.xy, v.zw, hi); return vec4<f32>(unpack2x16float(u.x), unpack2x16float(u.y)); }
#ifdef W_F16
struct WBlock { a: vec4<u32>, b: vec4<u32> }
fn wblock(i: u32) -> WBlock { return WBlock(texel(2u * i), texel(2u * i + 1u)); }
fn wquad(b: WBlock, q: u32) -> vec4<f32> { return th4(select(b.b, b.a, q < 2u), (q & 1u) != 0u); }
fn w4(i: u32) -> vec4<f32> { return th4(texel(i >> 1u), (i & 1u) != 0u); }
#else
struct WBlock { a: vec4<u32>, b: vec4<u32>, c: vec4<u32>, d: vec4<u32> }
fn wblock(i: u32) -> WBlock { let t = 4u * i; return WBlock(texel(t), texel(t + 1u), texel(t + 2u), texel(t + 3u)); }
fn wquad(b: WBlock, q: u32) -> vec4<f32> { return bitcast<vec4<f32>>(select(select(b.d, b.c, q == 2u), select(b.b, b.a, q == 0u), q < 2u)); }
fn w4(i: u32) -> vec4<f32> { return bitcast<vec4<f32>>(texel(i)); }
#endif
#else
@group(0) @binding(2) var<storage, read> w: array<vec4<u64>>;
#ifdef W_F16
// 16-value block `i` of the weights as loaded, and its quad q (0..3, a constant).
struct WBlock { a: vec4<u64> }
fn wblock(i: u32) -> WBlock { return WBlock(w[i]); }
fn wquad(b: WBlock, q: u32) -> vec4<f32> { return h4(b.a[q]); }
// Row-major quad i, for the shared helpers the wide kernels do not call (not valid with W_IL).
fn w4(i: u32) -> vec4<f32> { return h4(w[i >> 2u][i & 3u]); }
#else
struct WBlock { a: vec4<u64>, b: vec4<u64> }
fn wblock(i: u32) -> WBlock { return WBlock(w[2u * i], w[2u * i + 1u]); }
fn wquad(b: WBlock, q: u32) -> vec4<f32> {
    let v = select(b.b, b.a, q < 2u);
    if ((q & 1u) == 0u) { return f4(v.x, v.y); }
    return f4(v.z, v.w);
}
fn w4(i: u32) -> vec4<f32> { let v = w[i >> 1u]; if ((i & 1u) == 0u) { return f4(v.x, v.y); } return f4(v.z, v.w); }
#endif
#endif
#ifdef W_IL
// Interleaved layout (GpuWeight::interleaved): rows in groups of 64, and within a group the blocks
// ordered [block][row % 8][(row / 8) % 8], so one gemv_wide subgroup streams one contiguous run.
const W_BLOCK_STEP: u32 = 64u;
fn wbase(rows: vec4<u32>) -> vec4<u32> {
    return (rows / 64u) * (p.w_stride4 / 4u) * 64u + (rows % 8u) * 8u + (rows / 8u) % 8u;
}
#else
const W_BLOCK_STEP: u32 = 1u;
fn wbase(rows: vec4<u32>) -> vec4<u32> { return rows * (p.w_stride4 / 4u); }
#endif
// Block b of a row is block wbase(row) + b * W_BLOCK_STEP.

// Inputs xa..xd against 16-value block `i`.
fn w16(xa: vec4<f32>, xb: vec4<f32>, xc: vec4<f32>, xd: vec4<f32>, i: u32) -> f32 {
    let b = wblock(i);
    return (dot(xa, wquad(b, 0u)) + dot(xb, wquad(b, 1u))) + (dot(xc, wquad(b, 2u)) + dot(xd, wquad(b, 3u)));
}
#else
#ifdef W_F16
#ifdef W_U64
// Four halves per 64-bit word: one load where vec2<u32> takes two (llvmpipe loads per component;
// 5-15 % faster when the weights stream from memory).
@group(0) @binding(2) var<storage, read> w: array<u64>;
fn w4(i: u32) -> vec4<f32> { let v = w[i]; return vec4<f32>(half2(u32(v & 0xfffffffflu)), half2(u32(v >> 32u))); }
#else
@group(0) @binding(2) var<storage, read> w: array<vec2<u32>>;
fn w4(i: u32) -> vec4<f32> { let v = w[i]; return vec4<f32>(half2(v.x), half2(v.y)); }
#endif
#else
@group(0) @binding(2) var<storage, read> w: array<vec4<f32>>;
fn w4(i: u32) -> vec4<f32> { return w[i]; }
#endif
#endif
@group(0) @binding(3) var<storage, read> bias: array<f32>;
#ifdef OUT_TEX
// The output straight into the input texture of the matmul that reads it (gpu/fuse.rs; the
// subgroup tiles store it, subgroup_tile.wgsl): no residual, no split output.
@group(0) @binding(4) var out_t: texture_storage_2d<rgba32uint, write>;
#else
#ifdef RESIDUAL
@group(0) @binding(4) var<storage, read> res: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;
#else
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
#endif
#endif
