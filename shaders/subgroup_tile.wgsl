// Included by the 8-lane subgroup tile kernels (matmul_sg, matmul_sg16, conv1d_sg): one lane's
// accumulators for 8 tile rows x its 2 output columns, and the broadcast step that feeds them.

// a + (x.w0, x.w1): one input quad against two weight quads.
fn acc2(a: vec2<f32>, x: vec4<f32>, w0: vec4<f32>, w1: vec4<f32>) -> vec2<f32> {
    return a + vec2<f32>(dot(x, w0), dot(x, w1));
}

// Adds row r's input quad (held by lane r of `xl`) against the lane's two weight quads, r = 0..7.
fn rows8_acc(a: array<vec2<f32>, 8>, xl: vec4<f32>, w0: vec4<f32>, w1: vec4<f32>)
    -> array<vec2<f32>, 8> {
    return array<vec2<f32>, 8>(acc2(a[0], subgroupBroadcast(xl, 0u), w0, w1), acc2(a[1], subgroupBroadcast(xl, 1u), w0, w1),
        acc2(a[2], subgroupBroadcast(xl, 2u), w0, w1), acc2(a[3], subgroupBroadcast(xl, 3u), w0, w1),
        acc2(a[4], subgroupBroadcast(xl, 4u), w0, w1), acc2(a[5], subgroupBroadcast(xl, 5u), w0, w1),
        acc2(a[6], subgroupBroadcast(xl, 6u), w0, w1), acc2(a[7], subgroupBroadcast(xl, 7u), w0, w1));
}
