//! Codebook nearest neighbour (`shaders/codebook.wgsl`): x.c products by the matmul kernel, row
//! norms, then a per-row argmin. The codebook is an f32 weight matrix.

use super::uniforms::{CodebookParams, Uniform};
use super::linear::{linear_into, LinearKernel, RowViews};
use super::LinearOpts;
use crate::gpu::bounds::view_end;
use crate::gpu::{groups_for, Bind, BufRef, GTensor, GpuWeight, Graph, Kernel, WeightDType};

fn norms(g: &mut Graph, m: &BufRef, rows: usize, dim: usize, stride: usize) -> GTensor {
    let out = g.temp("norms", &[rows]);
    let k = Kernel { shader: "codebook", entry: "norms_main", defines: &["CB_NORMS"] };
    let binds = [Bind::read("m", m, view_end(0, &[(rows, stride)], dim)), Bind::write("norms", &out.buf, rows as u64)];
    g.dispatch("nearest_code", format!("norms {rows}x{dim}"), k, CodebookParams { rows: rows as u32, dim: dim as u32, codes: 0, stride: stride as u32 }.words(), &binds, groups_for(rows));
    out
}

/// One u32 code id per row of `x` (`[rows, dim]`).
pub fn nearest_code(g: &mut Graph, x: &GTensor, codebook: &GpuWeight) -> GTensor {
    let dim = *x.shape.last().unwrap();
    let (rows, codes) = (x.numel() / dim.max(1), codebook.rows);
    let out = g.temp("codes", &[rows]);
    let refusal = if codebook.dtype != WeightDType::F32 {
        Some("the codebook is kept in f32 so codes stay exact".to_string())
    } else if codebook.interleaved || codebook.is_texture() {
        Some("the codebook norms read row-major rows from a storage buffer".into())
    } else if dim != codebook.cols {
        Some(format!("latent dim {dim}, codebook dim {}", codebook.cols))
    } else {
        None
    };
    if let Some(why) = refusal {
        g.refuse("nearest_code", why);
        return out;
    }
    let xc = g.temp("x.c", &[rows, codes]);
    linear_into(g, x, rows, codebook, None, LinearOpts::default(), None, &xc, None, RowViews::default(), LinearKernel::Matmul);
    let xx = norms(g, &x.buf, rows, dim, dim);
    let cc = norms(g, &codebook.binding(), codes, dim, codebook.stride);
    let k = Kernel { shader: "codebook", entry: "main", defines: &[] };
    let binds = [
        Bind::read("xx", &xx.buf, rows as u64),
        Bind::read("xc", &xc.buf, (rows * codes) as u64),
        Bind::read("cc", &cc.buf, codes as u64),
        Bind::write("ids", &out.buf, rows as u64),
    ];
    g.dispatch("nearest_code", format!("codebook argmin {rows} of {codes}"), k, CodebookParams { rows: rows as u32, dim: dim as u32, codes: codes as u32, stride: 0 }.words(), &binds, groups_for(rows));
    out
}
