// Attention, decode variant for 8-lane subgroups (llvmpipe): a decode step's single query row,
// head dim 64, 8-aligned views, 64-bit integers. One subgroup per (batch, head, query row); lane l
// holds dims 8l..8l+8 of the query, of each key and value row (one 32-byte word each) and of the
// output, and the score is a butterfly sum over the lanes. attention_sg.wgsl keeps one query per
// lane instead, so with one query it idles 7 of 8 lanes and broadcasts every key and value dim.
// Same params and online softmax as attention.wgsl; no additive mask (the launcher checks).

// Query rows up to which the launcher picks this kernel over attention_sg.
const ATT_DEC_MAX_Q: u32 = 1u;

struct Params {
    batch: u32, q_len: u32, kv_len: u32, heads: u32, hd: u32, scale: f32, mask_mode: u32, q_pos0: u32,
    q_off: u32, q_rs: u32, q_bs: u32, k_off: u32, k_rs: u32, k_bs: u32, v_off: u32, v_rs: u32, v_bs: u32,
}
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> q: array<vec4<u64>>;
@group(0) @binding(4) var<storage, read> mask: array<f32>;
#include attention_out
#include words
#include kv_io

#include lanes

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let sg = linear_id(wid, nwg, lid) / 8u;
    // Keeps the (unread) mask binding in the layout.
    _ = arrayLength(&mask);
    // Whole subgroups leave together: every lane takes part in the shuffles.
    if (sg >= p.batch * p.heads * p.q_len) { return; }
    let i = sg % p.q_len;
    let h = (sg / p.q_len) % p.heads;
    let b = sg / (p.q_len * p.heads);
    let qw = f8(q[(p.q_off + b * p.q_bs + i * p.q_rs + h * p.hd) / 8u + lane]);
    let qa = qw.lo * p.scale;
    let qc = qw.hi * p.scale;
    var aa = vec4<f32>(0.0);
    var ac = vec4<f32>(0.0);
    var n_keys = p.kv_len;
    if (p.mask_mode == 1u) { n_keys = min(p.kv_len, p.q_pos0 + i + 1u); }
    var m = -3.4e38;
    var l = 0.0;
    let kb = (p.k_off + b * p.k_bs + h * p.hd) / 8u + lane;
    let vb = (p.v_off + b * p.v_bs + h * p.hd) / 8u + lane;
    for (var j = 0u; j < n_keys; j++) {
        let kw = k8(kb + j * (p.k_rs / 8u));
        let s = lanes_sum(dot(qa, kw.lo) + dot(qc, kw.hi));
        let m_new = max(m, s);
        let corr = exp(m - m_new);
        let e = exp(s - m_new);
        l = l * corr + e;
        let vw = v8(vb + j * (p.v_rs / 8u));
        aa = aa * corr + e * vw.lo;
        ac = ac * corr + e * vw.hi;
        m = m_new;
    }
    let inv = 1.0 / l;
    let ob = ((b * p.q_len + i) * p.heads * p.hd + h * p.hd) / 4u + 2u * lane;
    store4(ob, aa * inv);
    store4(ob + 1u, ac * inv);
}
