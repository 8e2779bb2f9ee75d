// Included by the subgroup kernels, built for subgroups of exactly LANES lanes (a LANES=N
// define, N = 4..64; launchers pick them only where the adapter's subgroup size is fixed at N).
// Work is indexed per subgroup from the subgroup_id builtin, and lanes by subgroup_invocation_id,
// never by local index / N: a driver need not number subgroups so.

// The index of this subgroup among the dispatch's subgroups (WG / LANES per workgroup).
fn subgroup_index(wid: vec3<u32>, nwg: vec3<u32>, sg: u32) -> u32 {
    return (wid.y * nwg.x + wid.x) * (WG / LANES) + sg;
}

// The sum over the subgroup's lanes, on every lane: xor shuffles with constant masks are
// register permutes on llvmpipe, where subgroupAdd is a loop over the lanes.
fn lanes_sum(x: f32) -> f32 {
    var s = x;
#for S in 0..LANES_LOG2
    s += subgroupShuffleXor(s, $(1 << S)u);
#endfor
    return s;
}
