// Included by the 8-lane subgroup kernels that reduce over a subgroup (attention_dec,
// layernorm_sg).

// The sum over the subgroup's 8 lanes, on every lane: xor shuffles with constant masks are
// register permutes on llvmpipe, where subgroupAdd is a loop over the lanes.
fn lanes_sum(x: f32) -> f32 {
    let a = x + subgroupShuffleXor(x, 1u);
    let b = a + subgroupShuffleXor(a, 2u);
    return b + subgroupShuffleXor(b, 4u);
}
