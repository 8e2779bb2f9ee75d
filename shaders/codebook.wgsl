// Codebook nearest neighbour: ids[r] = argmin_k |x_r|^2 - 2 x_r.c_k + |c_k|^2, the expression the
// official quantizer evaluates, keeping the first index on ties (as torch.min does).
//
// One workgroup per row. Invocation `lid` scans codes k = lid, lid + WG, ... keeping its first
// minimum; a tree reduction over (distance, index), smaller index on equal distance, then gives
// exactly the id of a sequential scan. Splitting the codes across the workgroup also keeps each
// invocation far below llvmpipe's loop limiter: gallivm ends every loop of an invocation once it
// has taken 65535 back-edges in total, silently. A single invocation scanning a 512 x 512 codebook
// (128 vec4 per code) crossed it and returned wrong ids.

struct Params { rows: u32, dim: u32, codes: u32, stride4: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> cb: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> ids: array<u32>;

var<workgroup> wg_dist: array<f32, WG>;
var<workgroup> wg_id: array<u32, WG>;

const NONE: u32 = 0xffffffffu;

fn xv(base: u32, d0: u32) -> vec4<f32> {
    var v = vec4<f32>(0.0);
    for (var i = 0u; i < 4u; i++) { if (d0 + i < p.dim) { v[i] = x[base + d0 + i]; } }
    return v;
}

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let r = wid.y * nwg.x + wid.x;
    var best = bitcast<f32>(0x7f800000u); // +inf: a NaN or infinite distance is never taken
    var best_k = NONE;
    if (r < p.rows) {
        let base = r * p.dim;
        var xx = 0.0;
        for (var d = 0u; d < p.stride4; d++) { let v = xv(base, d * 4u); xx += dot(v, v); }
        for (var k = lid; k < p.codes; k += WG) {
            var xc = 0.0;
            var cc = 0.0;
            for (var d = 0u; d < p.stride4; d++) {
                let c = cb[k * p.stride4 + d];
                xc += dot(xv(base, d * 4u), c);
                cc += dot(c, c);
            }
            let dist = xx - 2.0 * xc + cc;
            if (dist < best) { best = dist; best_k = k; }
        }
    }
    wg_dist[lid] = best;
    wg_id[lid] = best_k;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if (lid < s) {
            let od = wg_dist[lid + s];
            let oi = wg_id[lid + s];
            if (od < wg_dist[lid] || (od == wg_dist[lid] && oi < wg_id[lid])) {
                wg_dist[lid] = od;
                wg_id[lid] = oi;
            }
        }
        workgroupBarrier();
    }
    if (lid == 0u && r < p.rows) {
        // No finite distance at all: index 0, as the reference's scan from +inf gives.
        ids[r] = select(wg_id[0], 0u, wg_id[0] == NONE);
    }
}
