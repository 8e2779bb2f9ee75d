// LayerNorm, subgroup variant for 8-lane subgroups (llvmpipe): one subgroup per row, lane l reads
// quads l, l + 8, ... and the subgroup sums with subgroupAdd. Where layernorm.wgsl has one
// invocation walk its row element by element (a per-lane load loop per element, the other lanes
// idle), each load here serves four elements on all eight lanes. Same two passes (mean, then biased
// variance, eps inside the sqrt) and params; channels, offset and stride are multiples of 4.

struct Params { rows: u32, c: u32, eps: f32, x_offset: u32, x_stride: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> gamma: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> beta: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> out: array<vec4<f32>>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    // A whole subgroup shares its row, so it leaves (or stays) together.
    let row = linear_id(wid, nwg, lid) / 8u;
    if (row >= p.rows) { return; }
    let c4 = p.c / 4u;
    let base = (p.x_offset + row * p.x_stride) / 4u;
    var s = vec4<f32>(0.0);
    for (var i = lane; i < c4; i += 8u) { s += x[base + i]; }
    let mean = subgroupAdd(s.x + s.y + s.z + s.w) / f32(p.c);
    var v = vec4<f32>(0.0);
    for (var i = lane; i < c4; i += 8u) { let d = x[base + i] - mean; v += d * d; }
    let inv = 1.0 / sqrt(subgroupAdd(v.x + v.y + v.z + v.w) / f32(p.c) + p.eps);
    let ob = row * c4;
    for (var i = lane; i < c4; i += 8u) {
        out[ob + i] = (x[base + i] - mean) * inv * gamma[i] + beta[i];
    }
}
