//! Nearest upsampling in time (`shaders/upsample.wgsl`).

use crate::gpu::graph::Access;
use crate::gpu::{groups_for, GTensor, Graph, Kernel};

/// `[batch, t, c]` to `[batch, t * factor, c]`.
pub fn upsample_nearest(g: &mut Graph, x: &GTensor, factor: usize) -> GTensor {
    let (b, t, c) = (x.shape[0], x.shape[1], x.shape[2]);
    let out = g.temp("upsample", &[b, t * factor, c]);
    let k = Kernel { shader: "upsample", entry: "main", defines: &[] };
    g.dispatch(
        format!("upsample x{factor}"),
        k,
        &[b as u32, t as u32, c as u32, factor as u32],
        &[(&x.buf, Access::Read), (&out.buf, Access::Write)],
        groups_for(b * t * factor * c),
    );
    out
}
