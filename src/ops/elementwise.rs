//! `alpha a + beta b` with `b` broadcast (`shaders/elementwise.wgsl`).

use crate::gpu::graph::Access;
use crate::gpu::{groups_for, GTensor, Graph, Kernel};

/// `alpha * a[i] + beta * b[i % len(b)]`, shaped like `a`.
pub fn axpby(g: &mut Graph, a: &GTensor, b: &GTensor, alpha: f32, beta: f32) -> GTensor {
    let n = a.numel();
    assert!(b.numel() > 0 && n.is_multiple_of(b.numel()), "axpby: {} elements do not broadcast over {n}", b.numel());
    let out = g.temp("axpby", &a.shape);
    let k = Kernel { shader: "elementwise", entry: "main", defines: &[] };
    g.dispatch(
        format!("axpby {n}"),
        k,
        &[n as u32, b.numel() as u32, alpha.to_bits(), beta.to_bits()],
        &[(&a.buf, Access::Read), (&b.buf, Access::Read), (&out.buf, Access::Write)],
        groups_for(n),
    );
    out
}
