// Codebook nearest neighbour: ids[r] = argmin_k |x_r|^2 - 2 x_r.c_k + |c_k|^2, the expression the
// official quantizer evaluates, keeping the first index on ties (as torch.min does); a row with a
// NaN or infinite distance gets NON_FINITE_ID. The x.c_k
// products come from the matmul kernel; this file has the row norms and the argmin.
// Why split: llvmpipe stops any loop after 65535 iterations (counted over all entries of an
// inner loop), so a per-row loop over codes x dim (512 x 512) would silently end early.

struct Params { rows: u32, dim: u32, codes: u32, stride: u32 }
@group(0) @binding(0) var<uniform> p: Params;

#ifdef CB_NORMS
@group(0) @binding(1) var<storage, read> m: array<f32>;
@group(0) @binding(2) var<storage, read_write> norms: array<f32>;

// norms[r] = sum of squares of row r (row stride `stride`, `dim` values).
@compute @workgroup_size(WG)
fn norms_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let r = linear_id(wid, nwg, lid);
    if (r >= p.rows) { return; }
    var s = 0.0;
    for (var d = 0u; d < p.dim; d++) { let v = m[r * p.stride + d]; s += v * v; }
    norms[r] = s;
}
#else
@group(0) @binding(1) var<storage, read> xx: array<f32>;
@group(0) @binding(2) var<storage, read> xc: array<f32>;
@group(0) @binding(3) var<storage, read> cc: array<f32>;
@group(0) @binding(4) var<storage, read_write> ids: array<u32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let r = linear_id(wid, nwg, lid);
    if (r >= p.rows) { return; }
    var best = 3.4e38;
    var best_k = 0u;
    var bad = false;
    for (var k = 0u; k < p.codes; k++) {
        let dist = xx[r] - 2.0 * xc[r * p.codes + k] + cc[k];
        bad = bad || nan_or_any_inf(dist);
        // Strict < keeps the first index on ties.
        if (dist < best) { best = dist; best_k = k; }
    }
    // A latent (or codebook row) that is not finite has no nearest code.
    ids[r] = select(best_k, NON_FINITE_ID, bad);
}
#endif
