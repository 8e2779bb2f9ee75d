//! One step of a GRU recurrence over packed sequences, one direction (`shaders/gru.wgsl`): the
//! cell's gates and the packing rule, after the input and hidden projections (linear layers)
//! have been computed. A bidirectional GRU is two such steps per time step
//! (`model::evaluator::gru`); the scalar twin is [`crate::reference::gru`].

use super::uniforms::{GruParams, Uniform};
use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// `h' = GRUCell(gi[b, t], gh[b], h[b])` for every sequence `b` with `step < lens[b]` (at time
/// `t = step`, or `lens[b] - 1 - step` with `reverse`), `h` unchanged for the others.
/// `gi` is `[batch, t_len, 3 hidden]`, `gh` `[batch, 3 hidden]`, `h` `[batch, hidden]`, `lens`
/// `[batch]` u32 ids; returns `[batch, hidden]`.
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn gru_cell(g: &mut Graph, gi: &GTensor, gh: &GTensor, h: &GTensor, lens: &GTensor, step: usize, reverse: bool) -> GTensor {
    let (batch, t_len, three_h) = match gi.shape[..] {
        [b, t, c] => (b, t, c),
        _ => (0, 0, 0),
    };
    let hidden = three_h / 3;
    let out = g.temp("gru", &[batch, hidden]);
    let refusal = if gi.shape.len() != 3 {
        Some(format!("gi must be [batch, t, 3 hidden], got {:?}", gi.shape))
    } else if !three_h.is_multiple_of(3) {
        Some(format!("gi's last dimension {three_h} is not 3 x hidden"))
    } else if gh.numel() != batch * three_h {
        Some(format!("gh must be [batch, 3 hidden] = {batch}x{three_h}, got {:?}", gh.shape))
    } else if h.numel() != batch * hidden {
        Some(format!("h must be [batch, hidden] = {batch}x{hidden}, got {:?}", h.shape))
    } else if lens.numel() != batch {
        Some(format!("one length per sequence: {batch} sequences, {} lengths", lens.numel()))
    } else {
        None
    };
    if let Some(why) = refusal {
        g.refuse("gru", why);
        return out;
    }
    let k = Kernel { shader: "gru", entry: "main", defines: &[] };
    let dir = if reverse { "reverse" } else { "forward" };
    // The time a sequence reads from `gi` comes from `lens` in device memory, but the kernel
    // clamps each length to t_len, so every read is inside the `[batch, t_len, 3 hidden]` view.
    let (b, hd) = (batch as u64, hidden as u64);
    let binds = [
        Bind::read("gi", &gi.buf, b * t_len as u64 * 3 * hd),
        Bind::read("gh", &gh.buf, b * 3 * hd),
        Bind::read("h", &h.buf, b * hd),
        Bind::read("lens", &lens.buf, b),
        Bind::write("out", &out.buf, b * hd),
    ];
    g.dispatch("gru", format!("gru {dir} step {step} {batch}x{hidden}"), k, GruParams { batch: batch as u32, hidden: hidden as u32, t_len: t_len as u32, step: step as u32, reverse: reverse as u32 }.words(), &binds, groups_for(batch * hidden));
    out
}
