//! Strided block copy into an existing tensor (`shaders/copy.wgsl`): row selection, sampled ids into
//! their state, inputs realigned for the wide kernels, matmul and conv inputs into the input texture.

use super::uniforms::{CopyParams, Uniform};
use super::Strides;
use crate::gpu::bounds::view_end;
use crate::gpu::shaders::const_u32;
use crate::gpu::{groups_for, Bind, BufRef, GTensor, Graph, Kernel};

/// Elements per invocation for `rows` rows of `cols` (copy units): `COPY_RUN`, shortened until
/// the copy spans `COPY_MIN_GROUPS` workgroups (or runs are 1 long).
fn run_length(rows: usize, cols: usize) -> usize {
    let (max, groups) = (const_u32("copy", "COPY_RUN") as usize, const_u32("copy", "COPY_MIN_GROUPS") as usize);
    let want = groups * crate::gpu::WG as usize;
    let mut run = max;
    while run > 1 && rows * cols.div_ceil(run) < want {
        run /= 2;
    }
    run
}

/// Elements `0..end` of a `batch x rows x cols` block at `s`: what the copy touches of that side.
fn block_end(s: Strides, batch: usize, rows: usize, cols: usize) -> u64 {
    view_end(s.offset, &[(batch, s.batch_stride), (rows, s.row_stride)], cols)
}

/// Copies `batch x rows x cols` elements of `src` (at `ss`) into `dst` (at `ds`), in place. A
/// block that reaches past either tensor's buffer refuses the pass (`Graph::refuse`).
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn copy_strided(g: &mut Graph, src: &GTensor, ss: Strides, dst: &GTensor, ds: Strides, batch: usize, rows: usize, cols: usize) {
    // 8-aligned blocks are copied in 32-byte words where shaders have 64-bit integers, 4-aligned
    // ones in vec4s; into a texture (a KV cache, see `Gpu::state_texture`) always in words.
    let all = [cols, ss.offset, ss.row_stride, ss.batch_stride, ds.offset, ds.row_stride, ds.batch_stride];
    let into_texture = matches!(dst.buf, BufRef::Texture(..));
    if into_texture && !(g.words32 && all.iter().all(|v| v % 8 == 0)) {
        g.refuse("copy", format!("a copy into a texture takes 8-aligned blocks and 64-bit integers, got {all:?}"));
        return;
    }
    let (unit, defines): (usize, &'static [&'static str]) = if into_texture {
        (8, &["COPY_TEX"])
    } else if g.words32 && all.iter().all(|v| v % 8 == 0) {
        (8, &["COPY_WIDE"])
    } else if all.iter().all(|v| v % 4 == 0) {
        (4, &["COPY_VEC4"])
    } else {
        (1, &[])
    };
    let binds = [Bind::read("src", &src.buf, block_end(ss, batch, rows, cols)), Bind::write("dst", &dst.buf, block_end(ds, batch, rows, cols))];
    let cols = cols / unit;
    let run = run_length(batch * rows, cols);
    let u = |v: usize| v as u32;
    let params = CopyParams {
        batch: u(batch), rows: u(rows), cols: u(cols),
        src_off: u(ss.offset / unit), src_rs: u(ss.row_stride / unit), src_bs: u(ss.batch_stride / unit),
        dst_off: u(ds.offset / unit), dst_rs: u(ds.row_stride / unit), dst_bs: u(ds.batch_stride / unit),
        run: u(run),
    };
    let k = Kernel { shader: "copy", entry: "main", defines };
    let label = if into_texture { format!("copy to kv texture {batch}x{rows}x{cols}") } else { format!("copy x{unit} {batch}x{rows}x{cols}") };
    g.dispatch("copy", label, k, params.words(), &binds, groups_for(batch * rows * cols.div_ceil(run)));
}

/// Copies `rows x cols` elements of `src` (at `ss`; 8-aligned) into the device's input texture,
/// contiguous from texel 0 (see [`BufRef::InputTexture`]), and makes the graph's input texture
/// large enough for them.
pub fn copy_to_input_texture(g: &mut Graph, src: &GTensor, ss: Strides, rows: usize, cols: usize) {
    assert!([cols, ss.offset, ss.row_stride].iter().all(|v| v % 8 == 0), "the input texture takes 8-aligned rows");
    assert!(g.words32, "the input texture is written from 32-byte words (64-bit integers)");
    g.input_texture_bytes = g.input_texture_bytes.max((rows * cols * 4) as u64);
    // 32-byte source words, two texels each (textures go with 64-bit integers; see Gpu::textures).
    let cu = cols / 8;
    let run = run_length(rows, cu);
    let u = |v: usize| v as u32;
    let params = CopyParams { batch: 1, rows: u(rows), cols: u(cu), src_off: u(ss.offset / 8), src_rs: u(ss.row_stride / 8), src_bs: 0, dst_off: 0, dst_rs: u(cu), dst_bs: 0, run: u(run) };
    let k = Kernel { shader: "copy", entry: "main", defines: &["COPY_TEX"] };
    let binds = [Bind::read("src", &src.buf, view_end(ss.offset, &[(rows, ss.row_stride)], cols)), Bind::write("dst", &BufRef::InputTexture(0), (rows * cols) as u64)];
    g.dispatch("copy", format!("copy to texture {rows}x{cols}"), k, params.words(), &binds, groups_for(rows * cu.div_ceil(run)));
    if ss.offset == 0 && ss.row_stride == cols {
        g.input_texture_copy_of(src, (rows * cols * 4) as u64);
    }
}
