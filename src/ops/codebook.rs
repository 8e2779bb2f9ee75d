//! Codebook nearest neighbour (`shaders/codebook.wgsl`): x.c products by the matmul kernel, row
//! norms, then a per-row argmin. The codebook is an f32 weight matrix.

use super::linear::{linear_into, LinearKernel, RowViews};
use super::LinearOpts;
use crate::gpu::graph::Access;
use crate::gpu::{groups_for, BufRef, GTensor, GpuWeight, Graph, Kernel, WeightDType};

fn norms(g: &mut Graph, m: &BufRef, rows: usize, dim: usize, stride: usize) -> GTensor {
    let out = g.temp("norms", &[rows]);
    let k = Kernel { shader: "codebook", entry: "norms_main", defines: &["CB_NORMS"] };
    g.dispatch(format!("norms {rows}x{dim}"), k, &[rows as u32, dim as u32, 0, stride as u32], &[(m, Access::Read), (&out.buf, Access::Write)], groups_for(rows));
    out
}

/// One u32 code id per row of `x` (`[rows, dim]`).
pub fn nearest_code(g: &mut Graph, x: &GTensor, codebook: &GpuWeight) -> GTensor {
    assert_eq!(codebook.dtype, WeightDType::F32, "the codebook is kept in f32 so codes stay exact");
    assert!(!codebook.interleaved, "the codebook norms read row-major rows");
    let dim = *x.shape.last().unwrap();
    assert_eq!(dim, codebook.cols, "codebook: latent dim");
    let (rows, codes) = (x.numel() / dim, codebook.rows);
    let xc = g.temp("x.c", &[rows, codes]);
    linear_into(g, x, rows, codebook, None, LinearOpts::default(), None, &xc, None, RowViews::default(), LinearKernel::Matmul);
    let xx = norms(g, &x.buf, rows, dim, dim);
    let cc = norms(g, &BufRef::Fixed(codebook.buffer("codebook").clone()), codes, dim, codebook.stride);
    let out = g.temp("codes", &[rows]);
    let k = Kernel { shader: "codebook", entry: "main", defines: &[] };
    g.dispatch(
        format!("codebook argmin {rows} of {codes}"),
        k,
        &[rows as u32, dim as u32, codes as u32, 0],
        &[(&xx.buf, Access::Read), (&xc.buf, Access::Read), (&cc.buf, Access::Read), (&out.buf, Access::Write)],
        groups_for(rows),
    );
    out
}
