// Row-wise softmax (max-subtracted), one invocation per row.

struct Params { rows: u32, c: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let row = linear_id(wid, nwg, lid);
    if (row >= p.rows) { return; }
    let b = row * p.c;
    var m = -3.4e38;
    for (var i = 0u; i < p.c; i++) { m = max(m, x[b + i]); }
    var s = 0.0;
    for (var i = 0u; i < p.c; i++) { let e = exp(x[b + i] - m); out[b + i] = e; s += e; }
    let inv = 1.0 / s;
    for (var i = 0u; i < p.c; i++) { out[b + i] = out[b + i] * inv; }
}
