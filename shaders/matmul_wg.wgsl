// Linear layer for GPUs (the coalesced family), many rows: a workgroup computes a 32-row x 64-column
// output tile. Each k-step the workgroup stages 16 inputs of its 32 rows and 16 weights of its 64
// columns in workgroup memory, neighbouring invocations loading neighbouring quads (coalesced), then
// each invocation accumulates a 4 x 8 register tile from there: every staged input quad feeds 8
// output columns and every weight quad 4 rows without another trip to memory. Works for any (or no)
// subgroup size. Same params and variants as matmul.wgsl (no split output into a texture).

// Rows and columns of a workgroup's tile (8 x 8 invocations, 4 x 8 outputs each), inputs per step.
const MMW_TM: u32 = 32u;
const MMW_TN: u32 = 64u;
const MMW_TK: u32 = 16u;

#include linear_io

#include workgroup_tile

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let tiles_n = (p.n + MMW_TN - 1u) / MMW_TN;
    let tiles_m = (p.m + MMW_TM - 1u) / MMW_TM;
    let tile = wid.y * nwg.x + wid.x;
    // One tile per workgroup: the early return is uniform, so the barriers below are too.
    if (tile >= tiles_n * tiles_m) { return; }
    let m0 = (tile / tiles_n) * MMW_TM;
    let n0 = (tile % tiles_n) * MMW_TN;
    let ty = lid / 8u;
    let tx = lid % 8u;
    var acc = array<vec4<f32>, 8>(); // acc[j][r]: column tx + 8j, row 4ty + r
    let kb_n = (p.k + 3u) / 4u;
    for (var k0 = 0u; k0 < p.k; k0 += MMW_TK) {
        let kq0 = k0 / 4u;
        // Stage the inputs: quads lid and lid + 64 (row q / 4, quad q % 4), zero past k.
        for (var q = lid; q < 128u; q += WG) {
            let row = min(m0 + q / 4u, p.m - 1u);
            let kb = kq0 + q % 4u;
            xs[q] = select(vec4<f32>(0.0), x4_any(row, min(kb, kb_n - 1u) * 4u), kb < kb_n);
        }
        // And the weights: quads lid + 64i (column q / 4), zero past k (rows are padded to 4 only).
        for (var q = lid; q < 256u; q += WG) {
            let col = min(n0 + q / 4u, p.n - 1u);
            let kb = kq0 + q % 4u;
            ws[q] = select(vec4<f32>(0.0), w4(col * p.w_stride4 + min(kb, kb_n - 1u)), kb < kb_n);
        }
        workgroupBarrier();
        acc = tile_step(acc, ty, tx);
        // The next step overwrites the staged tiles.
        workgroupBarrier();
    }
    for (var j = 0u; j < 8u; j++) {
        let col = n0 + tx + 8u * j;
        let r = m0 + 4u * ty;
        store(r, col, acc[j].x);
        store(r + 1u, col, acc[j].y);
        store(r + 2u, col, acc[j].z);
        store(r + 3u, col, acc[j].w);
    }
}
