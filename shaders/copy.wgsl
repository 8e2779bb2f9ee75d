// Strided row copy: out[dst] = src[src] over (batch, rows, cols) with element offsets, row and
// batch strides on both sides. Writes K/V into preallocated caches at a position, picks rows.

struct Params {
    batch: u32, rows: u32, cols: u32,
    src_off: u32, src_rs: u32, src_bs: u32, dst_off: u32, dst_rs: u32, dst_bs: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    if (i >= p.batch * p.rows * p.cols) { return; }
    let c = i % p.cols;
    let r = (i / p.cols) % p.rows;
    let b = i / (p.cols * p.rows);
    dst[p.dst_off + b * p.dst_bs + r * p.dst_rs + c] = src[p.src_off + b * p.src_bs + r * p.src_rs + c];
}
