// Decode-shaped linear layer for a fixed subgroup width LANES with 64-bit integers: as gemv_sg.wgsl,
// but each weight load is a vec4<u64>, 32 bytes (16 halves or 8 floats; W_WIDE in weight_io).
// llvmpipe runs a storage load as a loop over the lanes whose per-lane overhead dwarfs the bytes
// moved, so the widest word is the cheapest per byte. The input comes in 4 * LANES-input chunks, one
// vec4 per lane, shared by subgroup broadcast 16 inputs at a time. Needs k % (4 * LANES) == 0 and row
// strides that are a multiple of 16 values (the launcher checks both); X4 variants, and X8
// (k % (8 * LANES) == 0, 8-aligned input rows: 8 inputs per lane). With W_IL the weights are
// interleaved so that each 8 lanes' 64 rows are one contiguous stream; W_TEX reads them from a texture.

const GEMV_WIDE_COLS: u32 = 8u;
// Inputs per chunk: k must be a multiple (X8: twice this).
const GEMV_WIDE_CHUNK: u32 = $(4 * LANES)u;

#include linear_io
#include lanes

// xa..xd (16 inputs) against block `blk` of the four rows whose block 0 is at `rows`.
fn dots16(xa: vec4<f32>, xb: vec4<f32>, xc: vec4<f32>, xd: vec4<f32>, rows: vec4<u32>, blk: u32) -> vec4<f32> {
    let o = blk * W_BLOCK_STEP;
    return vec4<f32>(w16(xa, xb, xc, xd, rows.x + o), w16(xa, xb, xc, xd, rows.y + o),
                     w16(xa, xb, xc, xd, rows.z + o), w16(xa, xb, xc, xd, rows.w + o));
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
    for (var r = 0u; r < p.m; r++) {
        var lo = vec4<f32>(0.0);
        var hi = vec4<f32>(0.0);
#ifdef X8
        // 8 * LANES-input chunks, 8 inputs per lane in one 32-byte word: half the input loads per
        // input (on llvmpipe they cost about as much per component as the texel fetches of 2 rows).
        for (var ch = 0u; ch < p.k / $(8 * LANES)u; ch++) {
            let xv = x8(r, (ch * LANES + lane) * 8u);
            let blk = ch * $(LANES / 2)u;
            // Unrolled: subgroupBroadcast takes a constant lane. Block b is lanes 2b and 2b + 1.
#for B in 0..LANES / 2
            {
                let xa = subgroupBroadcast(xv.lo, $(2 * B)u); let xb = subgroupBroadcast(xv.hi, $(2 * B)u);
                let xc = subgroupBroadcast(xv.lo, $(2 * B + 1)u); let xd = subgroupBroadcast(xv.hi, $(2 * B + 1)u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk + $(B)u);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk + $(B)u);
            }
#endfor
        }
#else
        for (var ch = 0u; ch < p.k / GEMV_WIDE_CHUNK; ch++) {
            let xl = x4(r, (ch * LANES + lane) * 4u);
            let blk = ch * $(LANES / 4)u;
            // Unrolled: subgroupBroadcast takes a constant lane. Block b is lanes 4b..4b + 3.
#for B in 0..LANES / 4
            {
                let xa = subgroupBroadcast(xl, $(4 * B)u); let xb = subgroupBroadcast(xl, $(4 * B + 1)u);
                let xc = subgroupBroadcast(xl, $(4 * B + 2)u); let xd = subgroupBroadcast(xl, $(4 * B + 3)u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk + $(B)u);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk + $(B)u);
            }
#endfor
        }
#endif
        store8(r, col, lo, hi);
    }
}
