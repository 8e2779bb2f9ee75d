// Token sampling, one invocation per batch row, over logits rows read at offset + row * stride,
// each row with its own draw (8 words: seed lo/hi, stream, 1/T, top-k, min tokens, greedy, 0).
// Greedy: argmax, first index on ties. Otherwise a multinomial draw from softmax(logits / T)
// restricted to the top-k (0 = all), with uniform u from a counter-based hash of
// (seed, stream, step): the same draw on any device, at any batch row, and in the CPU
// reference. `mask_id` (or 0xffffffff for none) is excluded while step < the row's min tokens
// (END before the minimum length). A row with a NaN or +inf logit gets NON_FINITE_ID
// (ops::NON_FINITE_ID), tested on the bits: a compiler may assume floats are never NaN.


struct Params {
    rows: u32, vocab: u32, offset: u32, stride: u32,
    step: u32, mask_id: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> logits: array<f32>;
@group(0) @binding(2) var<storage, read_write> ids: array<u32>;
@group(0) @binding(3) var<storage, read> draws: array<u32>;

fn pcg(x: u32) -> u32 {
    let s = x * 747796405u + 2891336453u;
    let w = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
    return (w >> 22u) ^ w;
}

fn uniform01(d: u32) -> f32 {
    let h = pcg(draws[d] ^ pcg(draws[d + 1u] ^ pcg(p.step ^ pcg(draws[d + 2u]))));
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

// Monotone map of f32 to u32 (larger float, larger key) and back.
fn order_key(v: f32) -> u32 {
    let b = bitcast<u32>(v);
    return select(b | 0x80000000u, ~b, (b & 0x80000000u) != 0u);
}
fn key_to_float(k: u32) -> f32 {
    return bitcast<f32>(select(~k, k & 0x7fffffffu, (k & 0x80000000u) != 0u));
}

fn logit(base: u32, i: u32, mask: u32, inv_temp: f32) -> f32 {
    if (i == mask) { return -3.4e38; }
    return logits[base + i] * inv_temp;
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let row = linear_id(wid, nwg, lid);
    if (row >= p.rows) { return; }
    let base = p.offset + row * p.stride;
    let d = row * 8u;
    let inv_temp = bitcast<f32>(draws[d + 3u]);
    let top_k = draws[d + 4u];
    let mask = select(0xffffffffu, p.mask_id, p.step < draws[d + 5u]);
    var mx = -3.4e38;
    var arg = 0u;
    var bad = false;
    for (var i = 0u; i < p.vocab; i++) {
        bad = bad || nan_or_inf(logits[base + i]);
        let l = logit(base, i, mask, inv_temp);
        if (l > mx) { mx = l; arg = i; }
    }
    if (bad) { ids[row] = NON_FINITE_ID; return; }
    if (draws[d + 6u] != 0u) { ids[row] = arg; return; }
    // Top-k threshold = the k-th largest logit, found by bisection over order-preserving u32 keys
    // of the floats (32 passes over the row: llvmpipe ends loops after 65535 iterations, so no
    // O(k * vocab) selection).
    var thr = -3.4e38;
    if (top_k > 0u && top_k < p.vocab) {
        var lo = 0u;
        var hi = 0xffffffffu;
        for (var it = 0u; it < 32u; it++) {
            let mid = lo + (hi - lo) / 2u + (hi - lo) % 2u;
            var c = 0u;
            for (var i = 0u; i < p.vocab; i++) { if (order_key(logit(base, i, mask, inv_temp)) >= mid) { c++; } }
            if (c >= top_k) { lo = mid; } else { hi = mid - 1u; }
        }
        thr = key_to_float(lo);
    }
    var total = 0.0;
    for (var i = 0u; i < p.vocab; i++) {
        let l = logit(base, i, mask, inv_temp);
        if (l >= thr && l > -3.4e38) { total += exp(l - mx); }
    }
    let goal = uniform01(d) * total;
    var cum = 0.0;
    var pick = arg;
    for (var i = 0u; i < p.vocab; i++) {
        let l = logit(base, i, mask, inv_temp);
        if (l >= thr && l > -3.4e38) {
            cum += exp(l - mx);
            if (cum > goal) { pick = i; break; }
        }
    }
    ids[row] = pick;
}
