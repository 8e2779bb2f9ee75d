// Linear layer y = act(x W^T + b) (+ residual), W in PyTorch's [out, in] layout, rows padded to 4.
// Register-blocked: each invocation computes an MM_TM x MM_TN output tile with vec4 loads and no
// workgroup memory (llvmpipe runs a workgroup on one thread; barriers and shared memory are slow there).
// Variants: W_F16 (weights packed as f16 pairs), RESIDUAL (adds a tensor of the output's shape),
// X4 (4-aligned input rows).

const MM_TM: u32 = 4u;
const MM_TN: u32 = 4u;

#include linear_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let id = linear_id(wid, nwg, lid);
    let tiles_n = (p.n + MM_TN - 1u) / MM_TN;
    let tiles_m = (p.m + MM_TM - 1u) / MM_TM;
    if (id >= tiles_n * tiles_m) { return; }
    let m0 = (id / tiles_n) * MM_TM;
    let n0 = (id % tiles_n) * MM_TN;
    // Rows past the edge are clamped for loading and dropped at the store.
    let r0 = min(m0, p.m - 1u); let r1 = min(m0 + 1u, p.m - 1u);
    let r2 = min(m0 + 2u, p.m - 1u); let r3 = min(m0 + 3u, p.m - 1u);
    let c0 = min(n0, p.n - 1u) * p.w_stride4; let c1 = min(n0 + 1u, p.n - 1u) * p.w_stride4;
    let c2 = min(n0 + 2u, p.n - 1u) * p.w_stride4; let c3 = min(n0 + 3u, p.n - 1u) * p.w_stride4;
    var a0 = vec4<f32>(0.0); var a1 = vec4<f32>(0.0); var a2 = vec4<f32>(0.0); var a3 = vec4<f32>(0.0);
    let kfull = p.k / 4u;
    for (var kb = 0u; kb < kfull; kb++) {
        let w0 = w4(c0 + kb); let w1 = w4(c1 + kb); let w2 = w4(c2 + kb); let w3 = w4(c3 + kb);
        let x0 = x4(r0, kb * 4u); let x1 = x4(r1, kb * 4u); let x2 = x4(r2, kb * 4u); let x3 = x4(r3, kb * 4u);
        a0 += vec4<f32>(dot(x0, w0), dot(x0, w1), dot(x0, w2), dot(x0, w3));
        a1 += vec4<f32>(dot(x1, w0), dot(x1, w1), dot(x1, w2), dot(x1, w3));
        a2 += vec4<f32>(dot(x2, w0), dot(x2, w1), dot(x2, w2), dot(x2, w3));
        a3 += vec4<f32>(dot(x3, w0), dot(x3, w1), dot(x3, w2), dot(x3, w3));
    }
    if (kfull * 4u < p.k) {
        let kb = kfull;
        let w0 = w4(c0 + kb); let w1 = w4(c1 + kb); let w2 = w4(c2 + kb); let w3 = w4(c3 + kb);
        let x0 = x4_tail(r0, kb * 4u); let x1 = x4_tail(r1, kb * 4u);
        let x2 = x4_tail(r2, kb * 4u); let x3 = x4_tail(r3, kb * 4u);
        a0 += vec4<f32>(dot(x0, w0), dot(x0, w1), dot(x0, w2), dot(x0, w3));
        a1 += vec4<f32>(dot(x1, w0), dot(x1, w1), dot(x1, w2), dot(x1, w3));
        a2 += vec4<f32>(dot(x2, w0), dot(x2, w1), dot(x2, w2), dot(x2, w3));
        a3 += vec4<f32>(dot(x3, w0), dot(x3, w1), dot(x3, w2), dot(x3, w3));
    }
    store(m0, n0, a0.x); store(m0, n0 + 1u, a0.y); store(m0, n0 + 2u, a0.z); store(m0, n0 + 3u, a0.w);
    store(m0 + 1u, n0, a1.x); store(m0 + 1u, n0 + 1u, a1.y); store(m0 + 1u, n0 + 2u, a1.z); store(m0 + 1u, n0 + 3u, a1.w);
    store(m0 + 2u, n0, a2.x); store(m0 + 2u, n0 + 1u, a2.y); store(m0 + 2u, n0 + 2u, a2.z); store(m0 + 2u, n0 + 3u, a2.w);
    store(m0 + 3u, n0, a3.x); store(m0 + 3u, n0 + 1u, a3.y); store(m0 + 3u, n0 + 2u, a3.z); store(m0 + 3u, n0 + 3u, a3.w);
}
