//! LayerNorm over the last dimension: one invocation per row (`shaders/layernorm.wgsl`), one
//! subgroup per row (`layernorm_sg.wgsl`, any fixed subgroup width), or in the coalesced family one workgroup per
//! row (`layernorm_coop.wgsl`).

use super::uniforms::{LayernormParams, Uniform};
use crate::gpu::shaders::const_u32;
use crate::gpu::{groups_for, groups_of, Bind, GTensor, Graph, Kernel};

/// `LN(x) * gamma + beta` for every row of `x`.
pub fn layernorm(g: &mut Graph, x: &GTensor, gamma: &GTensor, beta: &GTensor, eps: f32) -> GTensor {
    let c = *x.shape.last().unwrap();
    let rows = x.numel() / c.max(1);
    let out = g.temp("layernorm", &x.shape);
    let params = LayernormParams { rows: rows as u32, c: c as u32, eps, x_offset: 0, x_stride: c as u32 };
    // The subgroup variant reads vec4s: channels (and so the contiguous rows) must be 4-aligned.
    let f = g.class(crate::gpu::OpClass::Norm);
    let (shader, groups) = if f.subgroups && c.is_multiple_of(4) {
        // A subgroup per row, the rows dealt round-robin over at least LN_MIN_GROUPS groups.
        let per_group = (crate::gpu::WG / g.lanes) as usize;
        let groups = rows.div_ceil(per_group).max(rows.min(const_u32("layernorm_sg", "LN_MIN_GROUPS") as usize));
        ("layernorm_sg", groups_of(groups))
    } else if f.coalesced {
        ("layernorm_coop", groups_for(rows * crate::gpu::WG as usize))
    } else {
        ("layernorm", groups_for(rows))
    };
    // With 64-bit integers and 8-aligned rows, the subgroup variant reads and writes 32-byte words.
    let defines: &'static [&'static str] = if shader == "layernorm_sg" && g.words32 && c.is_multiple_of(8) { &["LN_X8"] } else { &[] };
    let defines = if shader == "layernorm_sg" { g.lanes_variant(defines) } else { defines };
    let k = Kernel { shader, entry: "main", defines };
    // Rows of c from 0 in, out (params: offset 0, stride c); gamma and beta are c long.
    let n = (rows * c) as u64;
    let per_row = if rows == 0 { 0 } else { c as u64 };
    let binds = [Bind::read("x", &x.buf, n), Bind::read("gamma", &gamma.buf, per_row), Bind::read("beta", &beta.buf, per_row), Bind::write("out", &out.buf, n)];
    g.dispatch("layernorm", format!("{shader} {rows}x{c}"), k, params.words(), &binds, groups);
    if super::has_texture_output(&k) {
        g.texture_output_capable();
    }
    out
}
