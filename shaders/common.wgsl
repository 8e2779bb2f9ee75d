// Shared by every kernel (prepended by the runtime): workgroup size, linear ids over 2-D folded
// dispatches, and the activations PyTorch uses.

const WG: u32 = 64u;

// Texels (16 bytes) per row of a weight texture (GpuWeight's texture store; W_TEX).
const W_TEX_ROW: u32 = 4096u;
fn tex_coords(texel: u32) -> vec2<u32> { return vec2<u32>(texel % W_TEX_ROW, texel / W_TEX_ROW); }

// Dispatches over 65535 groups are folded into 2-D; this rebuilds the linear invocation id.
fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: u32) -> u32 {
    return (wid.y * nwg.x + wid.x) * WG + lid;
}

// erf with |error| < 1.2e-7 (Numerical Recipes erfc, Chebyshev fit), enough for exact-erf GELU.
fn erf_f32(x: f32) -> f32 {
    let z = abs(x);
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t * exp(-z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 +
        t * (-0.18628806 + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 +
        t * (-0.82215223 + t * 0.17087277)))))))));
    let e = 1.0 - r;
    return select(-e, e, x >= 0.0);
}

fn relu(v: f32) -> f32 { return max(v, 0.0); }
fn gelu(v: f32) -> f32 { return 0.5 * v * (1.0 + erf_f32(v * 0.70710678118654752)); }
fn quick_gelu(v: f32) -> f32 { return v / (1.0 + exp(-1.702 * v)); }
// nn.LeakyReLU(0.2), the T2M evaluator's (Act::LeakyRelu, ops::LEAKY_SLOPE).
const LEAKY_SLOPE: f32 = 0.2;
fn leaky_relu(v: f32) -> f32 { return select(LEAKY_SLOPE * v, v, v >= 0.0); }

// By a run-time code, `Act as u32`: 0 none, 1 ReLU, 2 GELU, 3 QuickGELU, 4 LeakyReLU (the
// standalone activation kernel).
fn activate(v: f32, act: u32) -> f32 {
    switch act {
        case 1u: { return relu(v); }
        case 2u: { return gelu(v); }
        case 3u: { return quick_gelu(v); }
        case 4u: { return leaky_relu(v); }
        default: { return v; }
    }
}

// The epilogue's activation, fixed per pipeline by an ACT_* define (Act::define): llvmpipe runs
// every branch of a switch under a lane mask, so choosing at run time would compute erf and exp
// for every output.
fn act_fixed(v: f32) -> f32 {
#ifdef ACT_RELU
    return relu(v);
#else
#ifdef ACT_GELU
    return gelu(v);
#else
#ifdef ACT_QUICK_GELU
    return quick_gelu(v);
#else
#ifdef ACT_LEAKY_RELU
    return leaky_relu(v);
#else
    return v;
#endif
#endif
#endif
#endif
}

// The input's fused ReLU (X_RELU), fixed per pipeline like act_fixed.
fn x_act(v: vec4<f32>) -> vec4<f32> {
#ifdef X_RELU
    return max(v, vec4<f32>(0.0));
#else
    return v;
#endif
}

// Two f16 values packed in a u32 (low half first) to f32, with integer ops: llvmpipe lowers
// unpack2x16float to slow scalar code. Normals and zero/subnormals are exact; weights hold no
// inf or NaN.
fn half2(u: u32) -> vec2<f32> {
    let h = vec2<u32>(u & 0xffffu, u >> 16u);
    let sign = (h & vec2<u32>(0x8000u)) << vec2<u32>(16u);
    let mag = h & vec2<u32>(0x7fffu);
    let normal = bitcast<vec2<f32>>(sign | ((mag << vec2<u32>(13u)) + vec2<u32>(0x38000000u)));
    // Exponent 0: value = mantissa * 2^-24.
    let sub = bitcast<vec2<f32>>(sign | bitcast<vec2<u32>>(vec2<f32>(mag) * 5.9604644775390625e-8));
    return select(normal, sub, mag < vec2<u32>(0x0400u));
}

// The id a kernel writes where its inputs were not finite (ops::NON_FINITE_ID): the sampler's
// NaN or +inf logits, the codebook's NaN or infinite distances. Tested on the bits: a compiler
// may assume floats are never NaN.
const NON_FINITE_ID: u32 = 4294967040u; // 0xffffff00
fn nan_or_inf(v: f32) -> bool {
    let b = bitcast<u32>(v);
    return (b & 0x7fffffffu) > 0x7f800000u || b == 0x7f800000u;
}
fn nan_or_any_inf(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7fffffffu) >= 0x7f800000u;
}
