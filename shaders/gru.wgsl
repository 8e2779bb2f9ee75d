// One step of a GRU recurrence (torch.nn.GRU, gate order r, z, n) over a batch of packed
// sequences, one direction: the gate projections come in precomputed (gi = x W_ih^T + b_ih for
// every time step, gh = h W_hh^T + b_hh for this step), so this kernel is the cell's
// nonlinearity and the packing rule.
//   r = sigmoid(gi_r + gh_r),  z = sigmoid(gi_z + gh_z),  n = tanh(gi_n + r * gh_n)
//   h' = (1 - z) * n + z * h
// Sequence b has lens[b] steps (pack_padded_sequence): at step s the forward direction reads time
// s, the reverse one time lens[b] - 1 - s; from step lens[b] on, h is carried unchanged, so after
// the last step `out` holds each sequence's last state (torch's h_n).
// One invocation per (b, j) of the [batch, hidden] state.

struct Params { batch: u32, hidden: u32, t_len: u32, step: u32, reverse: u32 }
@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> gi: array<f32>;   // [batch, t_len, 3 hidden]
@group(0) @binding(2) var<storage, read> gh: array<f32>;   // [batch, 3 hidden]
@group(0) @binding(3) var<storage, read> h: array<f32>;    // [batch, hidden]
@group(0) @binding(4) var<storage, read> lens: array<u32>; // [batch]
@group(0) @binding(5) var<storage, read_write> out: array<f32>; // [batch, hidden]

fn sigmoid(v: f32) -> f32 { return 1.0 / (1.0 + exp(-v)); }

@compute @workgroup_size(WG)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, nwg, lid);
    if (i >= p.batch * p.hidden) { return; }
    let hd = p.hidden;
    let b = i / hd;
    let j = i % hd;
    // A length past the time steps given is read as all of them (the launcher's callers check).
    let len = min(lens[b], p.t_len);
    let prev = h[i];
    if (p.step >= len) {
        out[i] = prev;
        return;
    }
    let t = select(p.step, len - 1u - p.step, p.reverse != 0u);
    let x = (b * p.t_len + t) * 3u * hd + j;
    let y = b * 3u * hd + j;
    let r = sigmoid(gi[x] + gh[y]);
    let z = sigmoid(gi[x + hd] + gh[y + hd]);
    // tanh saturates in f32 long before |v| = 15; clamping keeps exp inside the driver's
    // tanh from overflowing.
    // clamp would turn a NaN into a bound: it is kept, as torch's tanh keeps it (tested on the
    // bits: a compiler may assume floats are never NaN).
    let v = gi[x + 2u * hd] + r * gh[y + 2u * hd];
    let nan = (bitcast<u32>(v) & 0x7fffffffu) > 0x7f800000u;
    let n = select(tanh(clamp(v, -15.0, 15.0)), v, nan);
    out[i] = (1.0 - z) * n + z * prev;
}
