// Embedding lookup: out[r, c] = table[ids[ids_offset + r], c], table stored like a weight matrix
// (rows padded to 4, f32 or W_F16 packed pairs; W_IL: interleaved, see weight_io.wgsl; W_TEX: in a
// texture).

struct Params { rows: u32, c: u32, stride: u32, ids_offset: u32, n_ids: u32 }
@group(0) @binding(0) var<uniform> p: Params;
#ifdef W_TEX
// The table's bytes in a texture (W_IL only; see weight_io.wgsl).
@group(0) @binding(1) var table: texture_storage_2d<rgba32uint, read>;
fn tword(i: u32) -> u32 { return textureLoad(table, tex_coords(i / 4u))[i % 4u]; }
#ifdef W_F16
fn tval(i: u32) -> f32 { let v = half2(tword(i / 2u)); return select(v.x, v.y, (i & 1u) == 1u); }
#else
fn tval(i: u32) -> f32 { return bitcast<f32>(tword(i)); }
#endif
#else
#ifdef W_F16
@group(0) @binding(1) var<storage, read> table: array<u32>;
fn tval(i: u32) -> f32 { let v = half2(table[i / 2u]); return select(v.x, v.y, (i & 1u) == 1u); }
#else
@group(0) @binding(1) var<storage, read> table: array<f32>;
fn tval(i: u32) -> f32 { return table[i]; }
#endif
#endif
@group(0) @binding(2) var<storage, read> ids: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    if (i >= p.rows * p.c) { return; }
    let r = i / p.c;
    let c = i % p.c;
    let id = min(ids[p.ids_offset + r], p.n_ids - 1u);
#ifdef W_IL
    // Interleaved table (GpuWeight::interleaved): 16-value blocks of 64-row groups.
    let blk = ((id / 64u) * (p.stride / 16u) + c / 16u) * 64u + (id % 8u) * 8u + (id / 8u) % 8u;
    out[i] = tval(blk * 16u + c % 16u);
#else
    out[i] = tval(id * p.stride + c);
#endif
}
