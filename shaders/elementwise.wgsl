// out[i] = alpha * a[i] + beta * b[i % b_len]: residual adds, scaling, broadcast adds (b_len
// shorter than n broadcasts b over the leading dimensions, e.g. a position table over frames).

struct Params { n: u32, b_len: u32, alpha: f32, beta: f32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    if (i >= p.n) { return; }
    out[i] = p.alpha * a[i] + p.beta * b[i % p.b_len];
}
