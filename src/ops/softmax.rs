//! Row-wise softmax (`shaders/softmax.wgsl`).

use crate::gpu::graph::Access;
use crate::gpu::{groups_for, GTensor, Graph, Kernel};

/// Softmax over the last dimension.
pub fn softmax(g: &mut Graph, x: &GTensor) -> GTensor {
    let c = *x.shape.last().unwrap();
    let rows = x.numel() / c;
    let out = g.temp("softmax", &x.shape);
    let k = Kernel { shader: "softmax", entry: "main", defines: &[] };
    g.dispatch(format!("softmax {rows}x{c}"), k, &[rows as u32, c as u32], &[(&x.buf, Access::Read), (&out.buf, Access::Write)], groups_for(rows));
    out
}
