// Included by the scalar layernorm kernels (layernorm, layernorm_coop): params and bindings.
// layernorm_sg declares the same params with vec4 views.

struct Params { rows: u32, c: u32, eps: f32, x_offset: u32, x_stride: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> gamma: array<f32>;
@group(0) @binding(3) var<storage, read> beta: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
