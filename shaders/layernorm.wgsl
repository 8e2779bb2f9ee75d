// LayerNorm over the last dimension, one invocation per row (two passes: mean, then variance,
// as torch does, biased variance, eps inside the sqrt).

#include layernorm_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let row = linear_id(wid, nwg, lid);
    if (row >= p.rows) { return; }
    let base = p.x_offset + row * p.x_stride;
    var sum = 0.0;
    for (var i = 0u; i < p.c; i++) { sum += x[base + i]; }
    let mean = sum / f32(p.c);
    var var_sum = 0.0;
    for (var i = 0u; i < p.c; i++) { let d = x[base + i] - mean; var_sum += d * d; }
    let inv = 1.0 / sqrt(var_sum / f32(p.c) + p.eps);
    let ob = row * p.c;
    for (var i = 0u; i < p.c; i++) {
        out[ob + i] = (x[base + i] - mean) * inv * gamma[i] + beta[i];
    }
}
