// Decode-shaped linear layer (a few rows, GEMV_MAX_M at most): one invocation per output column
// streams that weight row contiguously and reuses it for up to 4 input rows at a time. On llvmpipe this
// per-invocation contiguous read pattern is the fast one. Same params and variants as matmul.wgsl.

const GEMV_MAX_M: u32 = 8u;

struct Params {
    m: u32, n: u32, k: u32, w_stride4: u32,
    act: u32, has_bias: u32, x_relu: u32,
    x_offset: u32, x_stride: u32, out_offset: u32, out_stride: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
#ifdef X4
// Rows are 4-aligned (k, offset and stride multiples of 4): one vec4 load per 4 inputs.
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
#else
@group(0) @binding(1) var<storage, read> x: array<f32>;
#endif
#include weight_io

#ifdef X4
fn xv(row: u32, k0: u32) -> vec4<f32> {
    var v = x[(p.x_offset + row * p.x_stride + k0) / 4u];
    if (p.x_relu != 0u) { v = max(v, vec4<f32>(0.0)); }
    return v;
}
#else
fn xv(row: u32, k0: u32) -> vec4<f32> {
    let b = p.x_offset + row * p.x_stride;
    var v: vec4<f32>;
    if (k0 + 4u <= p.k) {
        v = vec4<f32>(x[b + k0], x[b + k0 + 1u], x[b + k0 + 2u], x[b + k0 + 3u]);
    } else {
        v = vec4<f32>(0.0);
        for (var i = 0u; i < 4u; i++) { if (k0 + i < p.k) { v[i] = x[b + k0 + i]; } }
    }
    if (p.x_relu != 0u) { v = max(v, vec4<f32>(0.0)); }
    return v;
}
#endif

fn finish(r: u32, col: u32, acc: f32) {
    if (r >= p.m) { return; }
    var v = acc;
    if (p.has_bias != 0u) { v += bias[col]; }
    v = activate(v, p.act);
    let o = p.out_offset + r * p.out_stride + col;
#ifdef RESIDUAL
    v += res[o];
#endif
    out[o] = v;
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let col = linear_id(wid, nwg, lid);
    if (col >= p.n) { return; }
    let base = col * p.w_stride4;
    let kb_n = (p.k + 3u) / 4u;
    // Rows in blocks of 4 with register accumulators (no private arrays: llvmpipe spills them);
    // the weight row is re-streamed once per block, from cache.
    for (var r0 = 0u; r0 < p.m; r0 += 4u) {
        var a0 = 0.0; var a1 = 0.0; var a2 = 0.0; var a3 = 0.0;
        let r1 = min(r0 + 1u, p.m - 1u); let r2 = min(r0 + 2u, p.m - 1u); let r3 = min(r0 + 3u, p.m - 1u);
        if (p.m - r0 == 1u) {
            // One row (batch-1 decode): four independent accumulator chains hide FMA latency.
            var kb = 0u;
            for (; kb + 4u <= kb_n; kb += 4u) {
                a0 += dot(xv(r0, kb * 4u), w4(base + kb));
                a1 += dot(xv(r0, kb * 4u + 4u), w4(base + kb + 1u));
                a2 += dot(xv(r0, kb * 4u + 8u), w4(base + kb + 2u));
                a3 += dot(xv(r0, kb * 4u + 12u), w4(base + kb + 3u));
            }
            for (; kb < kb_n; kb++) { a0 += dot(xv(r0, kb * 4u), w4(base + kb)); }
            a0 = (a0 + a1) + (a2 + a3);
        } else {
            for (var kb = 0u; kb < kb_n; kb++) {
                let wv = w4(base + kb);
                a0 += dot(xv(r0, kb * 4u), wv);
                a1 += dot(xv(r1, kb * 4u), wv);
                a2 += dot(xv(r2, kb * 4u), wv);
                a3 += dot(xv(r3, kb * 4u), wv);
            }
        }
        finish(r0, col, a0); finish(r0 + 1u, col, a1); finish(r0 + 2u, col, a2); finish(r0 + 3u, col, a3);
    }
}
