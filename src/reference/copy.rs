//! Strided copy of (batch, rows, cols) blocks from one tensor into another, in place.

use crate::ops::Strides;

/// Copies `batch x rows x cols` elements from `src` (at `ss`) into `dst` (at `ds`).
pub fn copy_strided(src: &[f32], ss: Strides, dst: &mut [f32], ds: Strides, batch: usize, rows: usize, cols: usize) {
    for b in 0..batch {
        for r in 0..rows {
            let s = ss.offset + b * ss.batch_stride + r * ss.row_stride;
            let d = ds.offset + b * ds.batch_stride + r * ds.row_stride;
            dst[d..d + cols].copy_from_slice(&src[s..s + cols]);
        }
    }
}
