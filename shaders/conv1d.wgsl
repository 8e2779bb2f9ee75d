// 1-D temporal convolution over time-major activations x[b, t, cin] -> out[b, t, cout].
// Weights are PyTorch's [cout, cin, k] permuted at upload to [cout, k, cin4] (cin4 = cin padded
// to 4) so both operands stream contiguously in cin. Register-blocked CV_TT time steps x CV_TN
// output channels per invocation. Fused: ReLU on the input (pre-activation residual blocks),
// nearest upsampling of the input by `up`, bias, ReLU on the output, and (RESIDUAL) a residual add.

const CV_TT: u32 = 4u;
const CV_TN: u32 = 4u;

#include conv_io

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let id = linear_id(wid, nwg, lid);
    let tiles_n = (p.cout + CV_TN - 1u) / CV_TN;
    let tiles_t = (p.t_out + CV_TT - 1u) / CV_TT;
    if (id >= tiles_n * tiles_t * p.batch) { return; }
    let b = id / (tiles_n * tiles_t);
    let rem = id % (tiles_n * tiles_t);
    let t0 = (rem / tiles_n) * CV_TT;
    let n0 = (rem % tiles_n) * CV_TN;
    let c0 = min(n0, p.cout - 1u) * p.w_stride4; let c1 = min(n0 + 1u, p.cout - 1u) * p.w_stride4;
    let c2 = min(n0 + 2u, p.cout - 1u) * p.w_stride4; let c3 = min(n0 + 3u, p.cout - 1u) * p.w_stride4;
    var a0 = vec4<f32>(0.0); var a1 = vec4<f32>(0.0); var a2 = vec4<f32>(0.0); var a3 = vec4<f32>(0.0);
    let nb = p.cin4 / 4u;
    for (var j = 0u; j < p.ksize; j++) {
        let s0 = src_row(t0, j); let s1 = src_row(t0 + 1u, j);
        let s2 = src_row(t0 + 2u, j); let s3 = src_row(t0 + 3u, j);
        let wj = j * nb;
        for (var cb = 0u; cb < nb; cb++) {
            let w0 = w4(c0 + wj + cb); let w1 = w4(c1 + wj + cb);
            let w2 = w4(c2 + wj + cb); let w3 = w4(c3 + wj + cb);
            let x0 = xload(b, s0, cb * 4u); let x1 = xload(b, s1, cb * 4u);
            let x2 = xload(b, s2, cb * 4u); let x3 = xload(b, s3, cb * 4u);
            a0 += vec4<f32>(dot(x0, w0), dot(x0, w1), dot(x0, w2), dot(x0, w3));
            a1 += vec4<f32>(dot(x1, w0), dot(x1, w1), dot(x1, w2), dot(x1, w3));
            a2 += vec4<f32>(dot(x2, w0), dot(x2, w1), dot(x2, w2), dot(x2, w3));
            a3 += vec4<f32>(dot(x3, w0), dot(x3, w1), dot(x3, w2), dot(x3, w3));
        }
    }
    store(b, t0, n0, a0.x); store(b, t0, n0 + 1u, a0.y); store(b, t0, n0 + 2u, a0.z); store(b, t0, n0 + 3u, a0.w);
    store(b, t0 + 1u, n0, a1.x); store(b, t0 + 1u, n0 + 1u, a1.y); store(b, t0 + 1u, n0 + 2u, a1.z); store(b, t0 + 1u, n0 + 3u, a1.w);
    store(b, t0 + 2u, n0, a2.x); store(b, t0 + 2u, n0 + 1u, a2.y); store(b, t0 + 2u, n0 + 2u, a2.z); store(b, t0 + 2u, n0 + 3u, a2.w);
    store(b, t0 + 3u, n0, a3.x); store(b, t0 + 3u, n0 + 1u, a3.y); store(b, t0 + 3u, n0 + 2u, a3.z); store(b, t0 + 3u, n0 + 3u, a3.w);
}
