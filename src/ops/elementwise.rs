//! `alpha a + beta b` with `b` broadcast (`shaders/elementwise.wgsl`).

use super::uniforms::{ElementwiseParams, Uniform};
use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// `alpha * a[i] + beta * b[i % len(b)]`, shaped like `a`.
pub fn axpby(g: &mut Graph, a: &GTensor, b: &GTensor, alpha: f32, beta: f32) -> GTensor {
    let n = a.numel();
    let out = g.temp("axpby", &a.shape);
    // The kernel takes i % len(b) (a u32 param).
    if b.numel() == 0 || b.numel() > u32::MAX as usize || !n.is_multiple_of(b.numel()) {
        g.refuse("axpby", format!("{} elements do not broadcast over {n}", b.numel()));
        return out;
    }
    let k = Kernel { shader: "elementwise", entry: "main", defines: &[] };
    let binds = [Bind::read("a", &a.buf, n as u64), Bind::read("b", &b.buf, b.numel().min(n) as u64), Bind::write("out", &out.buf, n as u64)];
    g.dispatch("axpby", format!("axpby {n}"), k, ElementwiseParams { n: n as u32, b_len: b.numel() as u32, alpha, beta }.words(), &binds, groups_for(n));
    out
}
