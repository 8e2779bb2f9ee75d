// Decode-shaped linear layer for 8-lane subgroups with 64-bit integers (llvmpipe): as gemv_sg.wgsl,
// but each weight load is a vec4<u64>, 32 bytes (16 halves or 8 floats; W_WIDE in weight_io).
// llvmpipe runs a storage load as a loop over the lanes whose per-lane overhead dwarfs the bytes
// moved, so the widest word is the cheapest per byte. The input comes in 32-input chunks, one vec4
// per lane, shared by subgroup broadcast 16 inputs at a time. Needs k % 32 == 0 and row strides
// that are a multiple of 16 values (the launcher checks both); X4 variants, and X8 (k % 64 == 0,
// 8-aligned input rows: 64-input chunks, 8 inputs per lane). With W_IL the weights are interleaved
// so that each subgroup's 64 rows are one contiguous stream; W_TEX reads them from a texture.

const GEMV_WIDE_COLS: u32 = 8u;

#include linear_io

// xa..xd (16 inputs) against block `blk` of the four rows whose block 0 is at `rows`.
fn dots16(xa: vec4<f32>, xb: vec4<f32>, xc: vec4<f32>, xd: vec4<f32>, rows: vec4<u32>, blk: u32) -> vec4<f32> {
    let o = blk * W_BLOCK_STEP;
    return vec4<f32>(w16(xa, xb, xc, xd, rows.x + o), w16(xa, xb, xc, xd, rows.y + o),
                     w16(xa, xb, xc, xd, rows.z + o), w16(xa, xb, xc, xd, rows.w + o));
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let col = linear_id(wid, nwg, lid) * GEMV_WIDE_COLS;
    // Only whole subgroups may leave early: every lane takes part in the broadcasts.
    if (col - lane * GEMV_WIDE_COLS >= p.n) { return; }
    // Block 0 of each of the 8 columns' weight rows, clamped to the last column: columns past the
    // edge are loaded but never stored.
    let last = vec4<u32>(p.n - 1u);
    let lo_rows = wbase(min(vec4<u32>(col) + vec4<u32>(0u, 1u, 2u, 3u), last));
    let hi_rows = wbase(min(vec4<u32>(col + 4u) + vec4<u32>(0u, 1u, 2u, 3u), last));
    for (var r = 0u; r < p.m; r++) {
        var lo = vec4<f32>(0.0);
        var hi = vec4<f32>(0.0);
#ifdef X8
        // 64-input chunks, 8 inputs per lane in one 32-byte word: half the input loads per input
        // (on llvmpipe they cost about as much per component as the texel fetches of 2 rows).
        for (var ch = 0u; ch < p.k / 64u; ch++) {
            let xv = x8(r, (ch * 8u + lane) * 8u);
            let blk = ch * 4u;
            // Unrolled: subgroupBroadcast takes a constant lane. Block b is lanes 2b and 2b + 1.
            {
                let xa = subgroupBroadcast(xv.lo, 0u); let xb = subgroupBroadcast(xv.hi, 0u);
                let xc = subgroupBroadcast(xv.lo, 1u); let xd = subgroupBroadcast(xv.hi, 1u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk);
            }
            {
                let xa = subgroupBroadcast(xv.lo, 2u); let xb = subgroupBroadcast(xv.hi, 2u);
                let xc = subgroupBroadcast(xv.lo, 3u); let xd = subgroupBroadcast(xv.hi, 3u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk + 1u);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk + 1u);
            }
            {
                let xa = subgroupBroadcast(xv.lo, 4u); let xb = subgroupBroadcast(xv.hi, 4u);
                let xc = subgroupBroadcast(xv.lo, 5u); let xd = subgroupBroadcast(xv.hi, 5u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk + 2u);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk + 2u);
            }
            {
                let xa = subgroupBroadcast(xv.lo, 6u); let xb = subgroupBroadcast(xv.hi, 6u);
                let xc = subgroupBroadcast(xv.lo, 7u); let xd = subgroupBroadcast(xv.hi, 7u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk + 3u);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk + 3u);
            }
        }
#else
        for (var ch = 0u; ch < p.k / 32u; ch++) {
            let xl = x4(r, (ch * 8u + lane) * 4u);
            let blk = ch * 2u;
            // Unrolled: subgroupBroadcast takes a constant lane.
            {
                let xa = subgroupBroadcast(xl, 0u); let xb = subgroupBroadcast(xl, 1u);
                let xc = subgroupBroadcast(xl, 2u); let xd = subgroupBroadcast(xl, 3u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk);
            }
            {
                let xa = subgroupBroadcast(xl, 4u); let xb = subgroupBroadcast(xl, 5u);
                let xc = subgroupBroadcast(xl, 6u); let xd = subgroupBroadcast(xl, 7u);
                lo += dots16(xa, xb, xc, xd, lo_rows, blk + 1u);
                hi += dots16(xa, xb, xc, xd, hi_rows, blk + 1u);
            }
        }
#endif
        store8(r, col, lo, hi);
    }
}
