// LayerNorm, subgroup variant (any fixed subgroup width LANES): one subgroup per row, lane l reads
// quads l, l + LANES, ... and the subgroup sums by xor shuffles. Where layernorm.wgsl has one
// invocation walk its row element by element (a per-lane load loop per element, the other lanes
// idle), each load here serves four elements on every lane. Same two passes (mean, then biased
// variance, eps inside the sqrt) and params; channels, offset and stride are multiples of 4 (of 8
// with LN_X8).

struct Params { rows: u32, c: u32, eps: f32, x_offset: u32, x_stride: u32 }
@group(0) @binding(0) var<uniform> p: Params;
#ifdef LN_X8
// Channels a multiple of 8, with 64-bit integers: everything in 32-byte words (8 floats), half the
// loads and stores of the vec4 form, each of which is a lane loop on llvmpipe.
@group(0) @binding(1) var<storage, read> x: array<vec4<u64>>;
@group(0) @binding(2) var<storage, read> gamma: array<vec4<u64>>;
@group(0) @binding(3) var<storage, read> beta: array<vec4<u64>>;
#include words
#ifdef OUT_TEX
// Rows straight into the input texture of the matmul that reads them (gpu/fuse.rs): word i is
// texels 2i and 2i + 1.
@group(0) @binding(4) var out_t: texture_storage_2d<rgba32uint, write>;
fn store8(i: u32, lo: vec4<f32>, hi: vec4<f32>) {
    textureStore(out_t, tex_coords(2u * i), bitcast<vec4<u32>>(lo));
    textureStore(out_t, tex_coords(2u * i + 1u), bitcast<vec4<u32>>(hi));
}
#else
@group(0) @binding(4) var<storage, read_write> out: array<vec4<u64>>;
fn store8(i: u32, lo: vec4<f32>, hi: vec4<f32>) { out[i] = word(lo, hi); }
#endif
#else
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> gamma: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> beta: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> out: array<vec4<f32>>;
#endif

// Workgroups a layernorm is spread over where it has the rows (the launcher's target): llvmpipe
// runs a workgroup on one thread, so the few rows of a decode step (one per sequence) would
// otherwise share one group. Row r goes to group r % groups, subgroup r / groups.
const LN_MIN_GROUPS: u32 = 4u;

#include lanes

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(subgroup_id) sg: u32, @builtin(subgroup_invocation_id) lane: u32) {
    // A whole subgroup shares its row, so it leaves (or stays) together.
    let row = (wid.y * nwg.x + wid.x) + sg * (nwg.x * nwg.y);
    if (row >= p.rows) { return; }
#ifdef LN_X8
    let c8 = p.c / 8u;
    let base = (p.x_offset + row * p.x_stride) / 8u;
    var s = vec4<f32>(0.0);
    for (var i = lane; i < c8; i += LANES) { let v = f8(x[base + i]); s += v.lo + v.hi; }
    let mean = lanes_sum(s.x + s.y + s.z + s.w) / f32(p.c);
    var v = vec4<f32>(0.0);
    for (var i = lane; i < c8; i += LANES) {
        let w = f8(x[base + i]);
        let d = w.lo - mean; let e = w.hi - mean;
        v += d * d + e * e;
    }
    let inv = 1.0 / sqrt(lanes_sum(v.x + v.y + v.z + v.w) / f32(p.c) + p.eps);
    let ob = row * c8;
    for (var i = lane; i < c8; i += LANES) {
        let w = f8(x[base + i]); let g = f8(gamma[i]); let b = f8(beta[i]);
        store8(ob + i, (w.lo - mean) * inv * g.lo + b.lo, (w.hi - mean) * inv * g.hi + b.hi);
    }
#else
    let c4 = p.c / 4u;
    let base = (p.x_offset + row * p.x_stride) / 4u;
    var s = vec4<f32>(0.0);
    for (var i = lane; i < c4; i += LANES) { s += x[base + i]; }
    let mean = lanes_sum(s.x + s.y + s.z + s.w) / f32(p.c);
    var v = vec4<f32>(0.0);
    for (var i = lane; i < c4; i += LANES) { let d = x[base + i] - mean; v += d * d; }
    let inv = 1.0 / sqrt(lanes_sum(v.x + v.y + v.z + v.w) / f32(p.c) + p.eps);
    let ob = row * c4;
    for (var i = lane; i < c4; i += LANES) {
        out[ob + i] = (x[base + i] - mean) * inv * gamma[i] + beta[i];
    }
#endif
}
