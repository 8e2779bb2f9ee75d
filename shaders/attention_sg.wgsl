// Attention, subgroup variant (any fixed subgroup width LANES) and head dim 32 or 64 (ATT_HD64).
// A subgroup takes LANES query rows of one (batch, head); lane l owns query l and keeps its q row
// and output accumulator in registers. Each key and value row is loaded once per subgroup, one quad
// per lane per 32 dims (RL = min(LANES, 8) lanes share them, SL = 8 / RL quads each), and
// broadcast to all lanes: 1 / LANES of the per-lane loads of attention.wgsl, which reloads every
// key for every query. Same params, masks and online softmax as attention.wgsl,
// but the additive mask (mask_mode 2) is compiled in (ATT_MASK_ADD): llvmpipe would run its
// masked load for every key otherwise. All offsets and strides are multiples of 4 (vec4 views).

#include attention_params
#let RL = min(LANES, 8)
#let SL = div(8, RL)
#include lanes
#ifdef ATT_X8
// Head dim 64 with 8-aligned views and 64-bit integers: q, k and v in 32-byte words, so a lane
// loads its key's and value's dims 8l..8l+8 in one load (half the lane loops of two quads). qa and
// aa then hold a row's even quads, qc and ac its odd ones.
@group(0) @binding(1) var<storage, read> q: array<vec4<u64>>;
#include words
#include kv_io
// The even (quads 2r) and odd (2r + 1) quads of the q row whose word 0 is base8, r = 0..7.
struct QRow { even: array<vec4<f32>, 8>, odd: array<vec4<f32>, 8> }
fn qrow(base8: u32) -> QRow {
    let w0 = f8(q[base8]); let w1 = f8(q[base8 + 1u]); let w2 = f8(q[base8 + 2u]); let w3 = f8(q[base8 + 3u]);
    let w4 = f8(q[base8 + 4u]); let w5 = f8(q[base8 + 5u]); let w6 = f8(q[base8 + 6u]); let w7 = f8(q[base8 + 7u]);
    return QRow(array<vec4<f32>, 8>(w0.lo, w1.lo, w2.lo, w3.lo, w4.lo, w5.lo, w6.lo, w7.lo),
                array<vec4<f32>, 8>(w0.hi, w1.hi, w2.hi, w3.hi, w4.hi, w5.hi, w6.hi, w7.hi));
}
#else
@group(0) @binding(1) var<storage, read> q: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> k: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> v: array<vec4<f32>>;
#endif
@group(0) @binding(4) var<storage, read> mask: array<f32>;
#include attention_out

fn visible_keys(i: u32) -> u32 {
    if (p.mask_mode == 1u) { return min(p.kv_len, p.q_pos0 + i + 1u); }
    return p.kv_len;
}

// A key or value row's quads (or halves of its words) as the lanes hold them: quad d in slot d / RL
// of lane d % RL.
alias Slots = array<vec4<f32>, $(SL)>;

// The row's 8 quads, on every lane.
fn bc8(x: Slots) -> array<vec4<f32>, 8> {
    return array<vec4<f32>, 8>(
#for D in 0..8
        subgroupBroadcast(x[$(div(D, RL))], $(D % RL)u),
#endfor
    );
}

fn dot8(a: array<vec4<f32>, 8>, b: array<vec4<f32>, 8>) -> f32 {
    return ((dot(a[0], b[0]) + dot(a[1], b[1])) + (dot(a[2], b[2]) + dot(a[3], b[3])))
        + ((dot(a[4], b[4]) + dot(a[5], b[5])) + (dot(a[6], b[6]) + dot(a[7], b[7])));
}

// a * corr + e * b where the key is seen, else a unchanged: a value row the query may not see
// (a causal mask over the block's later keys) is never multiplied in, even by 0 (0 * NaN is NaN).
fn update8(a: array<vec4<f32>, 8>, corr: f32, e: f32, b: array<vec4<f32>, 8>, seen: bool) -> array<vec4<f32>, 8> {
    return array<vec4<f32>, 8>(select(a[0], a[0] * corr + e * b[0], seen), select(a[1], a[1] * corr + e * b[1], seen),
        select(a[2], a[2] * corr + e * b[2], seen), select(a[3], a[3] * corr + e * b[3], seen),
        select(a[4], a[4] * corr + e * b[4], seen), select(a[5], a[5] * corr + e * b[5], seen),
        select(a[6], a[6] * corr + e * b[6], seen), select(a[7], a[7] * corr + e * b[7], seen));
}

#ifndef ATT_X8
fn row8(base4: u32) -> array<vec4<f32>, 8> {
    return array<vec4<f32>, 8>(q[base4], q[base4 + 1u], q[base4 + 2u], q[base4 + 3u], q[base4 + 4u],
        q[base4 + 5u], q[base4 + 6u], q[base4 + 7u]);
}
#endif

fn scaled(a: array<vec4<f32>, 8>, s: f32) -> array<vec4<f32>, 8> {
    return array<vec4<f32>, 8>(a[0] * s, a[1] * s, a[2] * s, a[3] * s, a[4] * s, a[5] * s, a[6] * s, a[7] * s);
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(subgroup_id) sgid: u32, @builtin(subgroup_invocation_id) lane: u32) {
    let sg = subgroup_index(wid, nwg, sgid);
    let qblocks = (p.q_len + LANES - 1u) / LANES;
    // Whole subgroups leave together: every lane takes part in the broadcasts.
    if (sg >= p.batch * p.heads * qblocks) { return; }
    let i0 = (sg % qblocks) * LANES;
    let li = lane % $(RL)u;
    let h = (sg / qblocks) % p.heads;
    let b = sg / (qblocks * p.heads);
    let i = min(i0 + lane, p.q_len - 1u);
#ifdef ATT_X8
    let qb = (p.q_off + b * p.q_bs + i * p.q_rs + h * p.hd) / 8u;
    let qr = qrow(qb);
    let qa = scaled(qr.even, p.scale);
    let qc = scaled(qr.odd, p.scale);
    var aa = array<vec4<f32>, 8>();
    var ac = array<vec4<f32>, 8>();
#else
    let qb = (p.q_off + b * p.q_bs + i * p.q_rs + h * p.hd) / 4u;
    let qa = scaled(row8(qb), p.scale);
    var aa = array<vec4<f32>, 8>();
#ifdef ATT_HD64
    let qc = scaled(row8(qb + 8u), p.scale);
    var ac = array<vec4<f32>, 8>();
#endif
#endif
#ifndef ATT_MASK_ADD
    // Keeps the (unread) mask binding in the layout.
    _ = arrayLength(&mask);
#endif
    let my_keys = visible_keys(i);
    // Causal visibility grows with the query index: the block's last row sees the most keys.
    let n_keys = visible_keys(min(i0 + LANES - 1u, p.q_len - 1u));
    var m = -3.4e38;
    var l = 0.0;
    for (var j = 0u; j < n_keys; j++) {
#ifdef ATT_X8
        let kwb = (p.k_off + b * p.k_bs + j * p.k_rs + h * p.hd) / 8u + li;
#for S in 0..SL
        let kw$(S) = k8(kwb + $(S * RL)u);
#endfor
        var s = dot8(qa, bc8(Slots(
#for S in 0..SL
            kw$(S).lo,
#endfor
        ))) + dot8(qc, bc8(Slots(
#for S in 0..SL
            kw$(S).hi,
#endfor
        )));
#else
        let kb = (p.k_off + b * p.k_bs + j * p.k_rs + h * p.hd) / 4u + li;
        var s = dot8(qa, bc8(Slots(
#for S in 0..SL
            k[kb + $(S * RL)u],
#endfor
        )));
#ifdef ATT_HD64
        s += dot8(qc, bc8(Slots(
#for S in 0..SL
            k[kb + $(8 + S * RL)u],
#endfor
        )));
#endif
#endif
#ifdef ATT_MASK_ADD
        s += mask[i * p.kv_len + j];
#endif
        let seen = j < my_keys;
        let m_new = select(m, max(m, s), seen);
        let corr = exp(m - m_new);
        let e = select(0.0, exp(s - m_new), seen);
        l = l * corr + e;
#ifdef ATT_X8
        let vwb = (p.v_off + b * p.v_bs + j * p.v_rs + h * p.hd) / 8u + li;
#for S in 0..SL
        let vw$(S) = v8(vwb + $(S * RL)u);
#endfor
        aa = update8(aa, corr, e, bc8(Slots(
#for S in 0..SL
            vw$(S).lo,
#endfor
        )), seen);
        ac = update8(ac, corr, e, bc8(Slots(
#for S in 0..SL
            vw$(S).hi,
#endfor
        )), seen);
#else
        let vb = (p.v_off + b * p.v_bs + j * p.v_rs + h * p.hd) / 4u + li;
        aa = update8(aa, corr, e, bc8(Slots(
#for S in 0..SL
            v[vb + $(S * RL)u],
#endfor
        )), seen);
#ifdef ATT_HD64
        ac = update8(ac, corr, e, bc8(Slots(
#for S in 0..SL
            v[vb + $(8 + S * RL)u],
#endfor
        )), seen);
#endif
#endif
        m = m_new;
    }
    if (i0 + lane >= p.q_len) { return; }
    let inv = 1.0 / l;
    let ob = ((b * p.q_len + i) * p.heads * p.hd + h * p.hd) / 4u;
#ifdef ATT_X8
    for (var d = 0u; d < 8u; d++) { store4(ob + 2u * d, aa[d] * inv); store4(ob + 2u * d + 1u, ac[d] * inv); }
#else
    for (var d = 0u; d < 8u; d++) { store4(ob + d, aa[d] * inv); }
#ifdef ATT_HD64
    for (var d = 0u; d < 8u; d++) { store4(ob + 8u + d, ac[d] * inv); }
#endif
#endif
}
