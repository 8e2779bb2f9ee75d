// Included by the conv1d kernels: their params, the input binding and loader (zero padding, fused
// input ReLU and nearest upsampling), the weight/bias/output bindings and the epilogue (bias,
// activation, residual, store).

struct Params {
    batch: u32, t_in: u32, t_out: u32, cin: u32, cout: u32, ksize: u32,
    stride: u32, pad: u32, dil: u32, up: u32, cin4: u32, w_stride4: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
#ifdef X_TEX
// With X4, for conv1d_sg on texture weights: the input copied into a texture first (contiguous),
// as llvmpipe loads texels far faster than storage buffers (every input quad is read once per
// tap and 16 output channels).
@group(0) @binding(1) var xt: texture_storage_2d<rgba32uint, read>;
#else
#ifdef X4
// cin % 4 == 0: every input quad is one aligned vec4 load (conv1d_sg).
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
#else
@group(0) @binding(1) var<storage, read> x: array<f32>;
#endif
#endif
#include weight_io

// Input row feeding output step `t` through tap `j`, or -1 when it falls in the zero padding.
fn src_row(t: u32, j: u32) -> i32 {
    let r = i32(t * p.stride + j * p.dil) - i32(p.pad);
    if (t >= p.t_out || r < 0 || r >= i32(p.t_in * p.up)) { return -1; }
    return r / i32(p.up);
}

fn xload(b: u32, row: i32, c0: u32) -> vec4<f32> {
    if (row < 0) { return vec4<f32>(0.0); }
    let base = (b * p.t_in + u32(row)) * p.cin;
#ifdef X_TEX
    var v = bitcast<vec4<f32>>(textureLoad(xt, tex_coords((base + c0) / 4u)));
#else
#ifdef X4
    var v = x[(base + c0) / 4u];
#else
    var v: vec4<f32>;
    if (c0 + 4u <= p.cin) {
        v = vec4<f32>(x[base + c0], x[base + c0 + 1u], x[base + c0 + 2u], x[base + c0 + 3u]);
    } else {
        v = vec4<f32>(0.0);
        for (var i = 0u; i < 4u; i++) { if (c0 + i < p.cin) { v[i] = x[base + c0 + i]; } }
    }
#endif
#endif
    v = x_act(v);
    return v;
}

fn store(b: u32, t: u32, co: u32, acc: f32) { store_biased(b, t, co, acc + bias_of(co)); }

// Channel co's bias (clamped to the last channel): the tile kernel loads it once per channel, as
// each load is a lane loop on llvmpipe.
fn bias_of(co: u32) -> f32 { return bias[min(co, p.cout - 1u)]; }

// store() of an output whose bias is already added.
fn store_biased(b: u32, t: u32, co: u32, biased: f32) {
    if (t >= p.t_out || co >= p.cout) { return; }
    // The activation is fixed per pipeline (ACT_* defines; see act_fixed).
    var v = act_fixed(biased);
    let o = (b * p.t_out + t) * p.cout + co;
#ifdef RESIDUAL
    v += res[o];
#endif
    out[o] = v;
}
