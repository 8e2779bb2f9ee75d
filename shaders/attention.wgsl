// Multi-head scaled dot-product attention, one invocation per (batch, head, query row), with an
// online softmax over the keys, so scores never touch memory. Q, K and V are strided views
// (offset, row stride, batch stride in elements) so packed QKV projections and preallocated KV
// caches are read in place. Masks: none; causal (query i at absolute position q_pos0 + i sees keys
// 0..=q_pos0 + i, which is also AttT2M's lower-triangular motion-word mask); or an additive
// [q_len, kv_len] mask buffer (the body-part attention mask, -1e20 where attention is barred).

const ATT_MAX_HD4: u32 = 32u; // head dim up to 128

#include attention_params
@group(0) @binding(1) var<storage, read> q: array<f32>;

// Keys query row i may see: all, or under the causal rule 0..=q_pos0 + i.
fn visible_keys(i: u32) -> u32 {
    if (p.mask_mode == 1u) { return min(p.kv_len, p.q_pos0 + i + 1u); }
    return p.kv_len;
}
@group(0) @binding(2) var<storage, read> k: array<f32>;
#ifndef ATT_WEIGHTS
@group(0) @binding(3) var<storage, read> v: array<f32>;
@group(0) @binding(4) var<storage, read> mask: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let id = linear_id(wid, nwg, lid);
    if (id >= p.batch * p.heads * p.q_len) { return; }
    let i = id % p.q_len;
    let h = (id / p.q_len) % p.heads;
    let b = id / (p.q_len * p.heads);
    let hd4 = p.hd / 4u;
    var qv: array<vec4<f32>, ATT_MAX_HD4>;
    var acc: array<vec4<f32>, ATT_MAX_HD4>;
    let qb = p.q_off + b * p.q_bs + i * p.q_rs + h * p.hd;
    for (var d = 0u; d < hd4; d++) {
        let o = qb + d * 4u;
        qv[d] = vec4<f32>(q[o], q[o + 1u], q[o + 2u], q[o + 3u]) * p.scale;
        acc[d] = vec4<f32>(0.0);
    }
    let n_keys = visible_keys(i);
    var m = -3.4e38;
    var l = 0.0;
    for (var j = 0u; j < n_keys; j++) {
        let kb = p.k_off + b * p.k_bs + j * p.k_rs + h * p.hd;
        var s = 0.0;
        for (var d = 0u; d < hd4; d++) {
            let o = kb + d * 4u;
            s += dot(qv[d], vec4<f32>(k[o], k[o + 1u], k[o + 2u], k[o + 3u]));
        }
        if (p.mask_mode == 2u) { s += mask[i * p.kv_len + j]; }
        let m_new = max(m, s);
        let corr = exp(m - m_new);
        let e = exp(s - m_new);
        l = l * corr + e;
        let vb = p.v_off + b * p.v_bs + j * p.v_rs + h * p.hd;
        for (var d = 0u; d < hd4; d++) {
            let o = vb + d * 4u;
            acc[d] = acc[d] * corr + e * vec4<f32>(v[o], v[o + 1u], v[o + 2u], v[o + 3u]);
        }
        m = m_new;
    }
    let inv = 1.0 / l;
    let ob = (b * p.q_len + i) * p.heads * p.hd + h * p.hd;
    for (var d = 0u; d < hd4; d++) {
        let a = acc[d] * inv;
        out[ob + d * 4u] = a.x; out[ob + d * 4u + 1u] = a.y;
        out[ob + d * 4u + 2u] = a.z; out[ob + d * 4u + 3u] = a.w;
    }
}

#else
// The attention weights themselves, [batch, heads, q_len, kv_len] (for attention maps).
@group(0) @binding(3) var<storage, read> mask: array<f32>;
@group(0) @binding(4) var<storage, read_write> probs: array<f32>;

@compute @workgroup_size(WG)
fn weights(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) lid: u32) {
    let id = linear_id(wid, nwg, lid);
    if (id >= p.batch * p.heads * p.q_len) { return; }
    let i = id % p.q_len;
    let h = (id / p.q_len) % p.heads;
    let b = id / (p.q_len * p.heads);
    let qb = p.q_off + b * p.q_bs + i * p.q_rs + h * p.hd;
    let n_keys = visible_keys(i);
    let pb = id * p.kv_len;
    var m = -3.4e38;
    for (var j = 0u; j < p.kv_len; j++) {
        var s = -3.4e38;
        if (j < n_keys) {
            let kb = p.k_off + b * p.k_bs + j * p.k_rs + h * p.hd;
            s = 0.0;
            for (var d = 0u; d < p.hd; d++) { s += q[qb + d] * p.scale * k[kb + d]; }
            if (p.mask_mode == 2u) { s += mask[i * p.kv_len + j]; }
        }
        probs[pb + j] = s;
        m = max(m, s);
    }
    var l = 0.0;
    for (var j = 0u; j < p.kv_len; j++) {
        var e = 0.0;
        if (j < n_keys) { e = exp(probs[pb + j] - m); }
        probs[pb + j] = e;
        l += e;
    }
    for (var j = 0u; j < p.kv_len; j++) { probs[pb + j] = probs[pb + j] / l; }
}
#endif
