// Attention, decode variant (any fixed subgroup width LANES): a decode step's single query row, head
// dim 64, 4-aligned views. RL = min(LANES, 8) lanes per (batch, head, query row), LANES / RL rows
// per subgroup; lane l of a row holds quads l, l + RL, .. of the query, of each key and value row
// and of the output, and the score is a butterfly sum over the row's lanes. attention_sg.wgsl keeps
// one query per lane instead, so with one query it idles all but one lane and broadcasts every key
// and value dim. With ATT_X8 (CPU devices: 8-aligned views, 64-bit integers) a lane holds 32-byte
// words l, l + RL, .. (dims 8w..8w+8) instead, one load each where llvmpipe loops over the lanes.
// Same params and online softmax as attention.wgsl; no additive mask (the launcher checks).

// Query rows up to which the launcher picks this kernel over attention_sg.
const ATT_DEC_MAX_Q: u32 = 1u;
#let RL = min(LANES, 8)
#let WPL = div(8, RL)
#let QPL = div(16, RL)
// Lanes per query row.
const ATT_DEC_ROW_LANES: u32 = $(RL)u;

#include attention_params
@group(0) @binding(4) var<storage, read> mask: array<f32>;
#include attention_out
#include lanes
#ifdef ATT_X8
@group(0) @binding(1) var<storage, read> q: array<vec4<u64>>;
#include words
#include kv_io
#else
@group(0) @binding(1) var<storage, read> q: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> k: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> v: array<vec4<f32>>;
#endif

// The sum over a row's RL lanes (xor masks below RL stay within the row's lanes).
fn row_sum(x: f32) -> f32 {
    var s = x;
#for S in 0..min(LANES_LOG2, 3)
    s += subgroupShuffleXor(s, $(1 << S)u);
#endfor
    return s;
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(subgroup_id) sgid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let rows = p.batch * p.heads * p.q_len;
    let first = subgroup_index(wid, nwg, sgid) * $(LANES / RL)u;
    // Keeps the (unread) mask binding in the layout.
    _ = arrayLength(&mask);
    // Whole subgroups leave together: every lane takes part in the shuffles. A row past the end
    // repeats the last one and stores nothing.
    if (first >= rows) { return; }
    let sg = min(first + lane / $(RL)u, rows - 1u);
    let li = lane % $(RL)u;
    let i = sg % p.q_len;
    let h = (sg / p.q_len) % p.heads;
    let b = sg / (p.q_len * p.heads);
#ifdef ATT_X8
    let qb = (p.q_off + b * p.q_bs + i * p.q_rs + h * p.hd) / 8u + li;
#for W in 0..WPL
    let qw$(W) = f8(q[qb + $(W * RL)u]);
    let qa$(W) = qw$(W).lo * p.scale;
    let qc$(W) = qw$(W).hi * p.scale;
    var aa$(W) = vec4<f32>(0.0);
    var ac$(W) = vec4<f32>(0.0);
#endfor
#else
    let qb = (p.q_off + b * p.q_bs + i * p.q_rs + h * p.hd) / 4u + li;
#for W in 0..QPL
    let q$(W) = q[qb + $(W * RL)u] * p.scale;
    var a$(W) = vec4<f32>(0.0);
#endfor
#endif
    var n_keys = p.kv_len;
    if (p.mask_mode == 1u) { n_keys = min(p.kv_len, p.q_pos0 + i + 1u); }
    var m = -3.4e38;
    var l = 0.0;
#ifdef ATT_X8
    let kb = (p.k_off + b * p.k_bs + h * p.hd) / 8u + li;
    let vb = (p.v_off + b * p.v_bs + h * p.hd) / 8u + li;
#else
    let kb = (p.k_off + b * p.k_bs + h * p.hd) / 4u + li;
    let vb = (p.v_off + b * p.v_bs + h * p.hd) / 4u + li;
#endif
    for (var j = 0u; j < n_keys; j++) {
        var part = 0.0;
#ifdef ATT_X8
#for W in 0..WPL
        let kw$(W) = k8(kb + j * (p.k_rs / 8u) + $(W * RL)u);
        part += dot(qa$(W), kw$(W).lo) + dot(qc$(W), kw$(W).hi);
#endfor
#else
#for W in 0..QPL
        part += dot(q$(W), k[kb + j * (p.k_rs / 4u) + $(W * RL)u]);
#endfor
#endif
        let s = row_sum(part);
        let m_new = max(m, s);
        let corr = exp(m - m_new);
        let e = exp(s - m_new);
        l = l * corr + e;
#ifdef ATT_X8
#for W in 0..WPL
        let vw$(W) = v8(vb + j * (p.v_rs / 8u) + $(W * RL)u);
        aa$(W) = aa$(W) * corr + e * vw$(W).lo;
        ac$(W) = ac$(W) * corr + e * vw$(W).hi;
#endfor
#else
#for W in 0..QPL
        a$(W) = a$(W) * corr + e * v[vb + j * (p.v_rs / 4u) + $(W * RL)u];
#endfor
#endif
        m = m_new;
    }
    if (first + lane / $(RL)u >= rows) { return; }
    let inv = 1.0 / l;
#ifdef ATT_X8
    let ob = ((b * p.q_len + i) * p.heads * p.hd + h * p.hd) / 4u + 2u * li;
#for W in 0..WPL
    store4(ob + $(2 * W * RL)u, aa$(W) * inv);
    store4(ob + $(2 * W * RL + 1)u, ac$(W) * inv);
#endfor
#else
    let ob = ((b * p.q_len + i) * p.heads * p.hd + h * p.hd) / 4u + li;
#for W in 0..QPL
    store4(ob + $(W * RL)u, a$(W) * inv);
#endfor
#endif
}
