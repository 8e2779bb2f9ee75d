// Included by the subgroup attention kernels: the output binding, quad (texel) i at a time. With
// OUT_TEX the output goes straight into the input texture of the matmul that reads it
// (gpu/fuse.rs), quad i as texel i.
#ifdef OUT_TEX
@group(0) @binding(5) var out_t: texture_storage_2d<rgba32uint, write>;
fn store4(i: u32, v: vec4<f32>) { textureStore(out_t, tex_coords(i), bitcast<vec4<u32>>(v)); }
#else
@group(0) @binding(5) var<storage, read_write> out: array<vec4<f32>>;
fn store4(i: u32, v: vec4<f32>) { out[i] = v; }
#endif
