//! One step of a GRU recurrence over packed sequences, one direction (`shaders/gru.wgsl`): the
//! cell's gates and the packing rule, after the input and hidden projections (linear layers)
//! have been computed. A bidirectional GRU is two such steps per time step
//! (`model::evaluator::gru`); the scalar twin is [`crate::reference::gru`].

use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// `h' = GRUCell(gi[b, t], gh[b], h[b])` for every sequence `b` with `step < lens[b]` (at time
/// `t = step`, or `lens[b] - 1 - step` with `reverse`), `h` unchanged for the others.
/// `gi` is `[batch, t_len, 3 hidden]`, `gh` `[batch, 3 hidden]`, `h` `[batch, hidden]`, `lens`
/// `[batch]` u32 ids; returns `[batch, hidden]`.
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn gru_cell(g: &mut Graph, gi: &GTensor, gh: &GTensor, h: &GTensor, lens: &GTensor, step: usize, reverse: bool) -> GTensor {
    let (batch, t_len, three_h) = (gi.shape[0], gi.shape[1], gi.shape[2]);
    assert_eq!(gi.shape.len(), 3, "gru: gi must be [batch, t, 3 hidden]");
    assert!(three_h.is_multiple_of(3), "gru: gi's last dimension {three_h} is not 3 x hidden");
    let hidden = three_h / 3;
    assert_eq!(gh.numel(), batch * three_h, "gru: gh must be [batch, 3 hidden]");
    assert_eq!(h.numel(), batch * hidden, "gru: h must be [batch, hidden]");
    assert_eq!(lens.numel(), batch, "gru: one length per sequence");
    let out = g.temp("gru", &[batch, hidden]);
    let k = Kernel { shader: "gru", entry: "main", defines: &[] };
    let dir = if reverse { "reverse" } else { "forward" };
    // The time a sequence reads from `gi` comes from `lens` in device memory: that binding's
    // range is not the launcher's to state, so the kernel keeps wgpu's bounds checks.
    let (b, hd) = (batch as u64, hidden as u64);
    let binds = [
        Bind::read_unknown("gi", &gi.buf),
        Bind::read("gh", &gh.buf, b * 3 * hd),
        Bind::read("h", &h.buf, b * hd),
        Bind::read("lens", &lens.buf, b),
        Bind::write("out", &out.buf, b * hd),
    ];
    g.dispatch("gru", format!("gru {dir} step {step} {batch}x{hidden}"), k, &[batch as u32, hidden as u32, t_len as u32, step as u32, reverse as u32], &binds, groups_for(batch * hidden));
    out
}
