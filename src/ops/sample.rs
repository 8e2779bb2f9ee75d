//! Token sampling on the device (`shaders/sample.wgsl`).

use super::uniforms::{SampleParams, Uniform};
use super::SampleSpec;
use crate::gpu::bounds::view_end;
use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// One u32 id per logits row; rows are read at `offset + r * stride`.
pub fn sample(g: &mut Graph, logits: &GTensor, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec) -> GTensor {
    let out = g.temp("ids", &[rows]);
    sample_into(g, logits, rows, vocab, offset, stride, spec, &out);
    out
}

/// [`sample`] into `out` (at least `rows` elements; a persistent state for pipelined decoding).
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn sample_into(g: &mut Graph, logits: &GTensor, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec, out: &GTensor) {
    let params = SampleParams { rows: rows as u32, vocab: vocab as u32, offset: offset as u32, stride: stride as u32, step: spec.step, mask_id: spec.mask_id.unwrap_or(u32::MAX) };
    let packed = spec.packed();
    let draws = g.input_u32("sample draws", &[packed.len().max(1)], &packed);
    let k = Kernel { shader: "sample", entry: "main", defines: &[] };
    // Each row's vocab logits at offset + r * stride; one id and one 8-word draw per row.
    let binds = [
        Bind::read("logits", &logits.buf, view_end(offset, &[(rows, stride)], vocab)),
        Bind::write("ids", &out.buf, rows as u64),
        Bind::read("draws", &draws.buf, rows as u64 * 8),
    ];
    g.dispatch("sample", format!("sample {rows}x{vocab}"), k, params.words(), &binds, groups_for(rows));
}
