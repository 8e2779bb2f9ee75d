// Strided row copy: dst[..] = src[..] over (batch, rows, cols) with element offsets, row and
// batch strides on both sides. Picks rows, writes into persistent states at a position.
// Each invocation copies one contiguous run of `run` (at most COPY_RUN) elements of one row, so
// there is no per-element index arithmetic (integer division does not vectorise on CPUs) and no
// loop runs anywhere near llvmpipe's 65535-iteration cap. The launcher shortens the runs of small
// copies so that they still span several workgroups: llvmpipe runs a workgroup on one thread.

const COPY_RUN: u32 = 64u;
// Workgroups a copy is spread over where its size allows (the launcher's target).
const COPY_MIN_GROUPS: u32 = 4u;

struct Params {
    batch: u32, rows: u32, cols: u32,
    src_off: u32, src_rs: u32, src_bs: u32, dst_off: u32, dst_rs: u32, dst_bs: u32, run: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
#ifdef COPY_TEX
// Into a texture, 16-byte texels in order (a matmul's or conv's input operand where its weights
// are textures too; see linear_io.wgsl): 8-aligned rows read as 32-byte words, two texels each
// (the widest per-lane load); all offsets and strides in 8-element units.
@group(0) @binding(1) var<storage, read> src: array<vec4<u64>>;
#include words
@group(0) @binding(2) var dst: texture_storage_2d<rgba32uint, write>;
#else
#ifdef COPY_WIDE
// 8-aligned rows, where shaders have 64-bit integers: 32-byte words (offsets, strides and cols in
// 8-element units), the cheapest per byte on llvmpipe, whose loads and stores run per lane.
@group(0) @binding(1) var<storage, read> src: array<vec4<u64>>;
@group(0) @binding(2) var<storage, read_write> dst: array<vec4<u64>>;
#else
#ifdef COPY_VEC4
// 4-aligned rows: the same copy in vec4s (offsets, strides and cols are in vec4 units here).
@group(0) @binding(1) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> dst: array<vec4<f32>>;
#else
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;
#endif
#endif
#endif

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    let runs = (p.cols + p.run - 1u) / p.run;
    if (i >= p.batch * p.rows * runs) { return; }
    let c0 = (i % runs) * p.run;
    let r = (i / runs) % p.rows;
    let b = i / (runs * p.rows);
    let s = p.src_off + b * p.src_bs + r * p.src_rs;
    let d = p.dst_off + b * p.dst_bs + r * p.dst_rs;
    let c1 = min(c0 + p.run, p.cols);
    for (var c = c0; c < c1; c++) {
#ifdef COPY_TEX
        let v = src[s + c];
        textureStore(dst, tex_coords(2u * (d + c)), u4(v.x, v.y));
        textureStore(dst, tex_coords(2u * (d + c) + 1u), u4(v.z, v.w));
#else
        dst[d + c] = src[s + c];
#endif
    }
}
