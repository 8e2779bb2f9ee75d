//! Standalone elementwise activation (`shaders/activation.wgsl`); the same code is fused into the
//! linear and conv epilogues.

use super::uniforms::{ActivationParams, Uniform};
use super::Act;
use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// `act(x)`, elementwise.
pub fn activation(g: &mut Graph, x: &GTensor, act: Act) -> GTensor {
    let n = x.numel();
    let out = g.temp("activation", &x.shape);
    let k = Kernel { shader: "activation", entry: "main", defines: &[] };
    let binds = [Bind::read("x", &x.buf, n as u64), Bind::write("out", &out.buf, n as u64)];
    g.dispatch("activation", format!("{act:?} {n}"), k, ActivationParams { n: n as u32, act: act as u32 }.words(), &binds, groups_for(n));
    out
}
