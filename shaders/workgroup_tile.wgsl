// Included by the workgroup-tiled kernels (matmul_wg, conv1d_wg): the 32 x 64 tile's staged
// operands in workgroup memory and the register-tile step. 8 x 8 invocations; invocation
// (ty, tx) accumulates rows 4ty..4ty + 3 of columns tx + 8j, j = 0..7 (columns strided so that
// neighbouring invocations read neighbouring staged quads).

var<workgroup> xs: array<vec4<f32>, 128>; // [row][quad]: 32 rows x 4 quads of the k-step
var<workgroup> ws: array<vec4<f32>, 256>; // [column][quad]: 64 columns x 4 quads

// acc[j] (rows 4ty.. of column tx + 8j) plus the staged k-step's 16 products.
fn tile_step(acc: array<vec4<f32>, 8>, ty: u32, tx: u32) -> array<vec4<f32>, 8> {
    var a = acc;
    for (var k = 0u; k < 4u; k++) {
        let x0 = xs[(4u * ty) * 4u + k];
        let x1 = xs[(4u * ty + 1u) * 4u + k];
        let x2 = xs[(4u * ty + 2u) * 4u + k];
        let x3 = xs[(4u * ty + 3u) * 4u + k];
        for (var j = 0u; j < 8u; j++) {
            let w = ws[(tx + 8u * j) * 4u + k];
            a[j] += vec4<f32>(dot(x0, w), dot(x1, w), dot(x2, w), dot(x3, w));
        }
    }
    return a;
}
