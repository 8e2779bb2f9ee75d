// Elementwise activation: ReLU, GELU (exact erf, as torch's default), QuickGELU (CLIP) or
// LeakyReLU(0.2) (the T2M evaluator).
// The same functions are fused into the matmul and conv epilogues.

struct Params { n: u32, act: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    if (i >= p.n) { return; }
    out[i] = activate(x[i], p.act);
}
