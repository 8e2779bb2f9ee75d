// Included by the kernels that read a weight matrix (matmul, gemv, conv1d): the weight binding
// (f32 rows, or W_F16: f16 pairs packed in u32, read as u64 words with W_U64), the bias, and the
// output with an optional fused residual (RESIDUAL). Bindings 2..5; the including kernel declares
// its params and input.

#ifdef W_F16
#ifdef W_U64
// Four halves per 64-bit word: one load where vec2<u32> takes two (llvmpipe loads per component;
// 5-15 % faster when the weights stream from memory).
@group(0) @binding(2) var<storage, read> w: array<u64>;
fn w4(i: u32) -> vec4<f32> { let v = w[i]; return vec4<f32>(half2(u32(v & 0xfffffffflu)), half2(u32(v >> 32u))); }
#else
@group(0) @binding(2) var<storage, read> w: array<vec2<u32>>;
fn w4(i: u32) -> vec4<f32> { let v = w[i]; return vec4<f32>(half2(v.x), half2(v.y)); }
#endif
#else
@group(0) @binding(2) var<storage, read> w: array<vec4<f32>>;
fn w4(i: u32) -> vec4<f32> { return w[i]; }
#endif
@group(0) @binding(3) var<storage, read> bias: array<f32>;
#ifdef RESIDUAL
@group(0) @binding(4) var<storage, read> res: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;
#else
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
#endif
