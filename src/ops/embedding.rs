//! Embedding lookup from a weight-layout table (`shaders/embedding.wgsl`).

use super::uniforms::{EmbeddingParams, Uniform};
use crate::gpu::{groups_for, Bind, GTensor, GpuWeight, Graph, Kernel, WeightDType};

/// Rows `ids[ids_offset .. ids_offset + rows]` of `table`; returns `[rows, table.cols]`.
pub fn embedding(g: &mut Graph, table: &GpuWeight, ids: &GTensor, ids_offset: usize, rows: usize) -> GTensor {
    let c = table.cols;
    let out = g.temp("embedding", &[rows, c]);
    // The kernel clamps ids to the table's last row: there must be one.
    if table.rows == 0 && rows * c > 0 {
        g.refuse("embedding", "the table has no rows");
        return out;
    }
    let defines: &'static [&'static str] = match (table.dtype == WeightDType::F16, table.interleaved, table.is_texture()) {
        (false, false, _) => &[],
        (true, false, _) => &["W_F16"],
        (false, true, false) => &["W_IL"],
        (true, true, false) => &["W_F16", "W_IL"],
        (false, true, true) => &["W_IL", "W_TEX"],
        (true, true, true) => &["W_F16", "W_IL", "W_TEX"],
    };
    let k = Kernel { shader: "embedding", entry: "main", defines };
    let tb = table.binding();
    let lookups = if c == 0 { 0 } else { rows };
    let binds = [
        Bind::weight("table", &tb, table),
        Bind::read("ids", &ids.buf, if lookups == 0 { 0 } else { (ids_offset as u64).saturating_add(rows as u64) }),
        Bind::write("out", &out.buf, (rows * c) as u64),
    ];
    g.dispatch("embedding", format!("embedding {rows}x{c}"), k, EmbeddingParams { rows: rows as u32, c: c as u32, stride: table.stride as u32, ids_offset: ids_offset as u32, n_ids: table.rows as u32 }.words(), &binds, groups_for(rows * c));
    out
}
