// The device's FMA rate, for `attt2m bench`'s roofline (diag/roofline.rs): each invocation runs
// 8 independent chains of vec4 fma `iters` times, with no memory traffic in the loop, and writes
// their sum. 64 FLOPs an iteration; the chains contract to B / (1 - A) = 0.5, so values stay finite.
// A = 1 - 2^-11 and B = 2^-12 exactly (reference/peak.rs).

struct Params { n: u32, iters: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> out: array<vec4<f32>>;

const FMA_A: f32 = 0.99951171875;
const FMA_B: f32 = 0.000244140625;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    if (i >= p.n) { return; }
    let a = vec4<f32>(FMA_A);
    let b = vec4<f32>(FMA_B);
    let v = x[i];
    var c0 = v; var c1 = v + 0.125; var c2 = v + 0.25; var c3 = v + 0.375;
    var c4 = v + 0.5; var c5 = v + 0.625; var c6 = v + 0.75; var c7 = v + 0.875;
    for (var t = 0u; t < p.iters; t++) {
        c0 = fma(c0, a, b); c1 = fma(c1, a, b); c2 = fma(c2, a, b); c3 = fma(c3, a, b);
        c4 = fma(c4, a, b); c5 = fma(c5, a, b); c6 = fma(c6, a, b); c7 = fma(c7, a, b);
    }
    out[i] = ((c0 + c1) + (c2 + c3)) + ((c4 + c5) + (c6 + c7));
}
