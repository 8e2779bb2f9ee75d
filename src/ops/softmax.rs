//! Row-wise softmax (`shaders/softmax.wgsl`).

use super::uniforms::{SoftmaxParams, Uniform};
use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// Softmax over the last dimension.
pub fn softmax(g: &mut Graph, x: &GTensor) -> GTensor {
    let c = *x.shape.last().unwrap();
    let rows = x.numel() / c.max(1);
    let out = g.temp("softmax", &x.shape);
    let k = Kernel { shader: "softmax", entry: "main", defines: &[] };
    let n = (rows * c) as u64;
    let binds = [Bind::read("x", &x.buf, n), Bind::write("out", &out.buf, n)];
    g.dispatch("softmax", format!("softmax {rows}x{c}"), k, SoftmaxParams { rows: rows as u32, c: c as u32 }.words(), &binds, groups_for(rows));
    out
}
