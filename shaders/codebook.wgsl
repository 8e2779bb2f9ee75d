// Codebook nearest neighbour: ids[r] = argmin_k |x_r|^2 - 2 x_r.c_k + |c_k|^2, the expression the
// official quantizer evaluates, keeping the first index on ties (as torch.min does).

struct Params { rows: u32, dim: u32, codes: u32, stride4: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> cb: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> ids: array<u32>;

fn xv(base: u32, d0: u32) -> vec4<f32> {
    var v = vec4<f32>(0.0);
    for (var i = 0u; i < 4u; i++) { if (d0 + i < p.dim) { v[i] = x[base + d0 + i]; } }
    return v;
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let r = linear_id(wid, nwg, lid);
    if (r >= p.rows) { return; }
    let base = r * p.dim;
    var xx = 0.0;
    for (var d = 0u; d < p.stride4; d++) { let v = xv(base, d * 4u); xx += dot(v, v); }
    var best = 3.4e38;
    var best_k = 0u;
    for (var k = 0u; k < p.codes; k++) {
        var xc = 0.0;
        var cc = 0.0;
        for (var d = 0u; d < p.stride4; d++) {
            let c = cb[k * p.stride4 + d];
            xc += dot(xv(base, d * 4u), c);
            cc += dot(c, c);
        }
        let dist = xx - 2.0 * xc + cc;
        if (dist < best) { best = dist; best_k = k; }
    }
    ids[r] = best_k;
}
