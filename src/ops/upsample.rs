//! Nearest upsampling in time (`shaders/upsample.wgsl`).

use super::uniforms::{UpsampleParams, Uniform};
use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// `[batch, t, c]` to `[batch, t * factor, c]`.
pub fn upsample_nearest(g: &mut Graph, x: &GTensor, factor: usize) -> GTensor {
    let (b, t, c) = (x.shape[0], x.shape[1], x.shape[2]);
    let out = g.temp("upsample", &[b, t * factor, c]);
    let k = Kernel { shader: "upsample", entry: "main", defines: &[] };
    // Every input row is read (when the factor is not 0), every output row written.
    let reads = if factor == 0 { 0 } else { b * t * c };
    let binds = [Bind::read("x", &x.buf, reads as u64), Bind::write("out", &out.buf, (b * t * factor * c) as u64)];
    g.dispatch("upsample", format!("upsample x{factor}"), k, UpsampleParams { batch: b as u32, t_in: t as u32, c: c as u32, factor: factor as u32 }.words(), &binds, groups_for(b * t * factor * c));
    out
}
