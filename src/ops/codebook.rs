//! Codebook nearest neighbour (`shaders/codebook.wgsl`), one workgroup per row. The codebook is
//! an f32 weight matrix.

use crate::gpu::graph::Access;
use crate::gpu::{groups_for, BufRef, GTensor, GpuWeight, Graph, Kernel, WeightDType};

/// One u32 code id per row of `x` (`[rows, dim]`).
pub fn nearest_code(g: &mut Graph, x: &GTensor, codebook: &GpuWeight) -> GTensor {
    assert_eq!(codebook.dtype, WeightDType::F32, "the codebook is kept in f32 so codes stay exact");
    let dim = *x.shape.last().unwrap();
    assert_eq!(dim, codebook.cols, "codebook: latent dim");
    let rows = x.numel() / dim;
    let out = g.temp("codes", &[rows]);
    let k = Kernel { shader: "codebook", entry: "main", defines: &[] };
    let cb = BufRef::Fixed(codebook.buf.clone());
    g.dispatch(
        format!("codebook {rows}x{dim} of {}", codebook.rows),
        k,
        &[rows as u32, dim as u32, codebook.rows as u32, (codebook.stride / 4) as u32],
        &[(&x.buf, Access::Read), (&cb, Access::Read), (&out.buf, Access::Write)],
        groups_for(rows * crate::gpu::WG as usize),
    );
    out
}
