//! Token sampling on the device (`shaders/sample.wgsl`).

use super::SampleSpec;
use crate::gpu::graph::Access;
use crate::gpu::{groups_for, GTensor, Graph, Kernel};

/// One u32 id per logits row; rows are read at `offset + r * stride`.
pub fn sample(g: &mut Graph, logits: &GTensor, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec) -> GTensor {
    let out = g.temp("ids", &[rows]);
    sample_into(g, logits, rows, vocab, offset, stride, spec, &out);
    out
}

/// [`sample`] into `out` (at least `rows` elements; a persistent state for pipelined decoding).
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn sample_into(g: &mut Graph, logits: &GTensor, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec, out: &GTensor) {
    assert!(out.numel() >= rows, "sample_into: {rows} ids do not fit a tensor of {}", out.numel());
    assert!(spec.rows.len() >= rows, "sample_into: {rows} rows but {} draws", spec.rows.len());
    let params = [rows as u32, vocab as u32, offset as u32, stride as u32, spec.step, spec.mask_id.unwrap_or(u32::MAX)];
    let draws = g.input_u32("sample draws", &[rows * 8], &spec.packed()[..rows * 8]);
    let k = Kernel { shader: "sample", entry: "main", defines: &[] };
    g.dispatch(
        format!("sample {rows}x{vocab}"),
        k,
        &params,
        &[(&logits.buf, Access::Read), (&out.buf, Access::Write), (&draws.buf, Access::Read)],
        groups_for(rows),
    );
}
