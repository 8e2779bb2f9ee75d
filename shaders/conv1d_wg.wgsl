// 1-D temporal convolution for GPUs (the coalesced family): as matmul_wg.wgsl, the convolution as
// a GEMM over (tap, input channel) with the input rows gathered per tap (zero padding, nearest
// upsampling and the input ReLU as conv1d.wgsl). A workgroup computes 32 time steps x 64 output
// channels; each k-step stages 16 (tap, channel) values of its 32 input rows and 64 weight rows in
// workgroup memory with coalesced loads, then each invocation accumulates a 4 x 8 register tile.
// Any (or no) subgroup size. Same params, weight layout ([cout, k, cin4]) and fusions as conv1d.wgsl.

const CVW_TT: u32 = 32u;
const CVW_TN: u32 = 64u;

#include conv_io

#include workgroup_tile

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let tiles_n = (p.cout + CVW_TN - 1u) / CVW_TN;
    let tiles_t = (p.t_out + CVW_TT - 1u) / CVW_TT;
    let tile = wid.y * nwg.x + wid.x;
    // One tile per workgroup: the early return is uniform, so the barriers below are too.
    if (tile >= tiles_n * tiles_t * p.batch) { return; }
    let b = tile / (tiles_n * tiles_t);
    let rem = tile % (tiles_n * tiles_t);
    let t0 = (rem / tiles_n) * CVW_TT;
    let n0 = (rem % tiles_n) * CVW_TN;
    let ty = lid / 8u;
    let tx = lid % 8u;
    var acc = array<vec4<f32>, 8>(); // acc[j][r]: channel n0 + tx + 8j, time step t0 + 4ty + r
    // Quads along k (taps x cin4 / 4); a quad never straddles two taps (cin4 % 4 == 0).
    let kq_n = p.ksize * (p.cin4 / 4u);
    let per_tap = p.cin4 / 4u;
    for (var kq0 = 0u; kq0 < kq_n; kq0 += 4u) {
        // The inputs: quad q % 4 of time step q / 4, zero in the padding and past k.
        for (var q = lid; q < 128u; q += WG) {
            let kq = kq0 + q % 4u;
            var v = vec4<f32>(0.0);
            if (kq < kq_n) {
                let src = src_row(t0 + q / 4u, kq / per_tap);
                v = xload(b, src, (kq % per_tap) * 4u);
            }
            xs[q] = v;
        }
        // The weights: quad q % 4 of channel q / 4 (clamped to the last channel: never stored).
        for (var q = lid; q < 256u; q += WG) {
            let co = min(n0 + q / 4u, p.cout - 1u);
            let kq = kq0 + q % 4u;
            ws[q] = select(vec4<f32>(0.0), w4(co * p.w_stride4 + min(kq, kq_n - 1u)), kq < kq_n);
        }
        workgroupBarrier();
        acc = tile_step(acc, ty, tx);
        // The next step overwrites the staged tiles.
        workgroupBarrier();
    }
    for (var j = 0u; j < 8u; j++) {
        let co = n0 + tx + 8u * j;
        let t = t0 + 4u * ty;
        store(b, t, co, acc[j].x);
        store(b, t + 1u, co, acc[j].y);
        store(b, t + 2u, co, acc[j].z);
        store(b, t + 3u, co, acc[j].w);
    }
}
