// Included by the 32-byte-word attention kernels (attention_sg with ATT_X8, attention_dec): key
// and value words (8 floats) from storage buffers, or with ATT_KV_TEX from a KV cache in a
// read-only storage texture (its floats' bits in order, two texels a word), whose loads llvmpipe
// inlines where a storage load is a loop over the lanes. Needs words.wgsl.
#ifdef ATT_KV_TEX
@group(0) @binding(2) var k: texture_storage_2d<rgba32uint, read>;
@group(0) @binding(3) var v: texture_storage_2d<rgba32uint, read>;
fn k8(word: u32) -> F8 {
    return F8(bitcast<vec4<f32>>(textureLoad(k, tex_coords(2u * word))), bitcast<vec4<f32>>(textureLoad(k, tex_coords(2u * word + 1u))));
}
fn v8(word: u32) -> F8 {
    return F8(bitcast<vec4<f32>>(textureLoad(v, tex_coords(2u * word))), bitcast<vec4<f32>>(textureLoad(v, tex_coords(2u * word + 1u))));
}
#else
@group(0) @binding(2) var<storage, read> k: array<vec4<u64>>;
@group(0) @binding(3) var<storage, read> v: array<vec4<u64>>;
fn k8(word: u32) -> F8 { return f8(k[word]); }
fn v8(word: u32) -> F8 { return f8(v[word]); }
#endif
