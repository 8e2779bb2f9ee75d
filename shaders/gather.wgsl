// Index gather from up to three sources: map[i] = (source << 30) | index, source 0 = a, 1 = b,
// 2 = c; 0xffffffff gives 0. Rearranges feature vectors into body-part tokens, prepends the part
// tokens, reads out part-major features, concatenates rows.

struct Params { n: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> c: array<f32>;
@group(0) @binding(4) var<storage, read> map: array<u32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    if (i >= p.n) { return; }
    let m = map[i];
    var v = 0.0;
    let idx = m & 0x3fffffffu;
    switch (m >> 30u) {
        case 0u: { v = a[idx]; }
        case 1u: { v = b[idx]; }
        case 2u: { v = c[idx]; }
        default: { v = 0.0; }
    }
    out[i] = v;
}
