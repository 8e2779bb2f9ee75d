//! Standalone elementwise activation (`shaders/activation.wgsl`); the same code is fused into the
//! linear and conv epilogues.

use super::Act;
use crate::gpu::graph::Access;
use crate::gpu::{groups_for, GTensor, Graph, Kernel};

/// `act(x)`, elementwise.
pub fn activation(g: &mut Graph, x: &GTensor, act: Act) -> GTensor {
    let n = x.numel();
    let out = g.temp("activation", &x.shape);
    let k = Kernel { shader: "activation", entry: "main", defines: &[] };
    g.dispatch(format!("{act:?} {n}"), k, &[n as u32, act as u32], &[(&x.buf, Access::Read), (&out.buf, Access::Write)], groups_for(n));
    out
}
