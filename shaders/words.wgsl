// Included by the kernels that move 32-byte words (vec4<u64>: 8 floats or 16 halves), where shaders
// have 64-bit integers: llvmpipe runs a storage load or store as a loop over the lanes per
// component, so the widest word is the cheapest per byte. (Not in common.wgsl: every kernel would
// then need 64-bit integers.)

// Floats 0..4 of words a and b (two floats per u64, low first).
fn f4(a: u64, b: u64) -> vec4<f32> { return bitcast<vec4<f32>>(u4(a, b)); }
fn u4(a: u64, b: u64) -> vec4<u32> { return vec4<u32>(u32(a & 0xfffffffflu), u32(a >> 32u), u32(b & 0xfffffffflu), u32(b >> 32u)); }

// A word's 8 floats as two quads.
struct F8 { lo: vec4<f32>, hi: vec4<f32> }
fn f8(w: vec4<u64>) -> F8 { return F8(f4(w.x, w.y), f4(w.z, w.w)); }

// Two quads as one word.
fn word(lo: vec4<f32>, hi: vec4<f32>) -> vec4<u64> {
    let a = vec4<u64>(bitcast<vec4<u32>>(lo));
    let b = vec4<u64>(bitcast<vec4<u32>>(hi));
    return vec4<u64>(a.x | (a.y << 32u), a.z | (a.w << 32u), b.x | (b.y << 32u), b.z | (b.w << 32u));
}
