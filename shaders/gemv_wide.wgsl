// Decode-shaped linear layer for a fixed subgroup width LANES with 64-bit integers: as gemv_sg.wgsl,
// but each weight load is a vec4<u64>, 32 bytes (16 halves or 8 floats; W_WIDE in weight_io).
// llvmpipe runs a storage load as a loop over the lanes whose per-lane overhead dwarfs the bytes
// moved, so the widest word is the cheapest per byte. The input comes in 4 * LANES-input chunks, one
// vec4 per lane, shared by subgroup broadcast 16 inputs at a time. Needs k % (4 * LANES) == 0 and row
// strides that are a multiple of 16 values (the launcher checks both); X4 variants, and X8
// (k % (8 * LANES) == 0, 8-aligned input rows: 8 inputs per lane). With W_IL the weights are
// interleaved so that each 8 lanes' 64 rows are one contiguous stream; W_TEX reads them from a texture.
// ROWS2 / ROWS4: 2 or 4 input rows per pass over the weights (ggml's mul_mat_vec with ncols > 1):
// each weight block is loaded and unpacked once for all of them, the sums in the same order as one
// row's, so a row's outputs do not depend on the rows beside it.

const GEMV_WIDE_COLS: u32 = 8u;
// Inputs per chunk: k must be a multiple (X8: twice this).
const GEMV_WIDE_CHUNK: u32 = $(4 * LANES)u;

#ifdef ROWS4
#let R = 4
#else
#ifdef ROWS2
#let R = 2
#else
#let R = 1
#endif
#endif

#ifdef X8
#let IPL = 8
#else
#let IPL = 4
#endif
#let BPC = div(IPL * LANES, 16)

#include linear_io
#include lanes

// Block i's 16 weights, unpacked once for every row.
struct W16 { a: vec4<f32>, b: vec4<f32>, c: vec4<f32>, d: vec4<f32> }
fn wload16(i: u32) -> W16 { let b = wblock(i); return W16(wquad(b, 0u), wquad(b, 1u), wquad(b, 2u), wquad(b, 3u)); }
// As w16 (weight_io), on weights already loaded.
fn d16(xa: vec4<f32>, xb: vec4<f32>, xc: vec4<f32>, xd: vec4<f32>, w: W16) -> f32 {
    return (dot(xa, w.a) + dot(xb, w.b)) + (dot(xc, w.c) + dot(xd, w.d));
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(subgroup_id) sg: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let col0 = subgroup_index(wid, nwg, sg) * LANES * GEMV_WIDE_COLS;
    // Only whole subgroups may leave early: every lane takes part in the broadcasts.
    if (col0 >= p.n) { return; }
    let col = col0 + lane * GEMV_WIDE_COLS;
    // Block 0 of each of the 8 columns' weight rows, clamped to the last column: columns past the
    // edge are loaded but never stored.
    let last = vec4<u32>(p.n - 1u);
    let lo_rows = wbase(min(vec4<u32>(col) + vec4<u32>(0u, 1u, 2u, 3u), last));
    let hi_rows = wbase(min(vec4<u32>(col + 4u) + vec4<u32>(0u, 1u, 2u, 3u), last));
    for (var r0 = 0u; r0 < p.m; r0 += $(R)u) {
        // Rows past the last are the last again: computed, never stored.
#for J in 0..R
        let row$(J) = min(r0 + $(J)u, p.m - 1u);
        var lo$(J) = vec4<f32>(0.0);
        var hi$(J) = vec4<f32>(0.0);
#endfor
        // Chunks of IPL * LANES inputs, IPL per lane: X8 reads 8 in one 32-byte word (half the
        // input loads per input; on llvmpipe they cost about as much per component as the texel
        // fetches of 2 rows), else 4. BPC 16-value blocks per chunk.
        for (var ch = 0u; ch < p.k / $(IPL * LANES)u; ch++) {
#for J in 0..R
#ifdef X8
            let xv$(J) = x8(row$(J), (ch * LANES + lane) * 8u);
#else
            let xl$(J) = x4(row$(J), (ch * LANES + lane) * 4u);
#endif
#endfor
            let blk = ch * $(BPC)u;
            // Unrolled: subgroupBroadcast takes a constant lane. Block b is lanes 2b and 2b + 1
            // (X8), or lanes 4b..4b + 3.
#for B in 0..BPC
            {
#for J in 0..R
#ifdef X8
                let xa$(J) = subgroupBroadcast(xv$(J).lo, $(2 * B)u); let xb$(J) = subgroupBroadcast(xv$(J).hi, $(2 * B)u);
                let xc$(J) = subgroupBroadcast(xv$(J).lo, $(2 * B + 1)u); let xd$(J) = subgroupBroadcast(xv$(J).hi, $(2 * B + 1)u);
#else
                let xa$(J) = subgroupBroadcast(xl$(J), $(4 * B)u); let xb$(J) = subgroupBroadcast(xl$(J), $(4 * B + 1)u);
                let xc$(J) = subgroupBroadcast(xl$(J), $(4 * B + 2)u); let xd$(J) = subgroupBroadcast(xl$(J), $(4 * B + 3)u);
#endif
#endfor
                let o = (blk + $(B)u) * W_BLOCK_STEP;
                {
                    let w0 = wload16(lo_rows.x + o); let w1 = wload16(lo_rows.y + o); let w2 = wload16(lo_rows.z + o); let w3 = wload16(lo_rows.w + o);
#for J in 0..R
                    lo$(J) += vec4<f32>(d16(xa$(J), xb$(J), xc$(J), xd$(J), w0), d16(xa$(J), xb$(J), xc$(J), xd$(J), w1),
                                        d16(xa$(J), xb$(J), xc$(J), xd$(J), w2), d16(xa$(J), xb$(J), xc$(J), xd$(J), w3));
#endfor
                }
                {
                    let w0 = wload16(hi_rows.x + o); let w1 = wload16(hi_rows.y + o); let w2 = wload16(hi_rows.z + o); let w3 = wload16(hi_rows.w + o);
#for J in 0..R
                    hi$(J) += vec4<f32>(d16(xa$(J), xb$(J), xc$(J), xd$(J), w0), d16(xa$(J), xb$(J), xc$(J), xd$(J), w1),
                                        d16(xa$(J), xb$(J), xc$(J), xd$(J), w2), d16(xa$(J), xb$(J), xc$(J), xd$(J), w3));
#endfor
                }
            }
#endfor
        }
#for J in 0..R
        if (r0 + $(J)u < p.m) { store8(r0 + $(J)u, col, lo$(J), hi$(J)); }
#endfor
    }
}
