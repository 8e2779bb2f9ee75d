//! Strided block copy into an existing tensor (`shaders/copy.wgsl`): K/V cache appends.

use super::Strides;
use crate::gpu::graph::Access;
use crate::gpu::{groups_for, GTensor, Graph, Kernel};

/// Copies `batch x rows x cols` elements of `src` (at `ss`) into `dst` (at `ds`), in place.
#[allow(clippy::too_many_arguments)]
pub fn copy_strided(g: &mut Graph, src: &GTensor, ss: Strides, dst: &GTensor, ds: Strides, batch: usize, rows: usize, cols: usize) {
    let params = [
        batch as u32, rows as u32, cols as u32,
        ss.offset as u32, ss.row_stride as u32, ss.batch_stride as u32,
        ds.offset as u32, ds.row_stride as u32, ds.batch_stride as u32,
    ];
    let k = Kernel { shader: "copy", entry: "main", defines: &[] };
    g.dispatch(format!("copy {batch}x{rows}x{cols}"), k, &params, &[(&src.buf, Access::Read), (&dst.buf, Access::Write)], groups_for(batch * rows * cols));
}
