// The uniform block of the attention kernels (attention, attention_sg, attention_dec; the Rust
// side is ops::uniforms::AttentionParams): q, k and v are read at offset + b * batch stride +
// i * row stride + h * hd. mask_mode: 0 none, 1 causal (key j visible to query i where
// j <= q_pos0 + i), 2 additive (a [q_len, kv_len] mask).
struct Params {
    batch: u32, q_len: u32, kv_len: u32, heads: u32, hd: u32, scale: f32, mask_mode: u32, q_pos0: u32,
    q_off: u32, q_rs: u32, q_bs: u32, k_off: u32, k_rs: u32, k_bs: u32, v_off: u32, v_rs: u32, v_bs: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
