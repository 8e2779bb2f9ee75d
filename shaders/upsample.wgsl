// Nearest-neighbour upsampling in time: out[b, t, c] = x[b, t / factor, c]
// (torch.nn.Upsample(scale_factor=2, mode='nearest') on [b, c, t]).

struct Params { batch: u32, t_in: u32, c: u32, factor: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    let t_out = p.t_in * p.factor;
    if (i >= p.batch * t_out * p.c) { return; }
    let c = i % p.c;
    let t = (i / p.c) % t_out;
    let b = i / (p.c * t_out);
    out[i] = x[(b * p.t_in + t / p.factor) * p.c + c];
}
