//! Linear layers: register-blocked matmul (`shaders/matmul.wgsl`) for many rows, a streaming GEMV
//! (`shaders/gemv.wgsl`, `gemv_sg.wgsl` / `gemv_wide.wgsl` with fixed-width subgroups, or
//! `gemv_coop.wgsl` with coalesced reads on GPUs) for the few rows of a decode step.

use super::uniforms::{LinearParams, Uniform};
use super::variant::{InputRead, WeightRead, WeightWords};
use super::{LinearOpts, Strides};
use crate::gpu::bounds::view_end;
use crate::gpu::graph::Access;
use crate::gpu::shaders::{const_u32, const_u32_for, with_defines};
use crate::gpu::{groups_for, Bind, GTensor, GpuWeight, Graph, Kernel};

/// Which kind of kernel a caller asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinearKernel {
    /// By row count: a GEMV for one row, and for up to [`GEMV_WIDE_MAX_ROWS`] where the wide GEMV
    /// runs (it reads each weight once for several rows); a tiled matmul otherwise (the other
    /// GEMVs re-read the weights per row, and the tiles beat them from two rows up on llvmpipe).
    Auto,
    /// A tiled matmul even for one row (the codebook search).
    Matmul,
}

/// The kernel a request resolves to on a graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Resolved {
    /// 4x4 register-blocked tiles, one per invocation (portable).
    Matmul4x4,
    /// 32x64 tiles, one per workgroup, staged in workgroup memory with coalesced loads (the
    /// coalesced family: GPUs of any subgroup size).
    MatmulWorkgroup,
    /// 8 x 2·LANES tiles (up to 8 rows) or 16 x 2·LANES tiles, one per subgroup, input rows shared
    /// by subgroup broadcast; weights in 32-byte words where the graph allows wide loads and k is
    /// a multiple of 16.
    MatmulSubgroup,
    /// Each invocation streams a few weight rows (output columns) once per input row.
    GemvColumns,
    /// As `GemvColumns`, with the input shared by subgroup broadcast.
    GemvSubgroup,
    /// As `GemvSubgroup`, reading the weights 32 bytes per load (64-bit integers, k whole
    /// chunks, 4-aligned input rows; `GemvSubgroup` otherwise). Interleaved weights always take it.
    GemvWide,
    /// A workgroup per few output columns, its invocations striding along k (coalesced reads),
    /// partial sums reduced in workgroup memory (after `subgroupAdd` where there are subgroups).
    GemvCooperative,
}

/// Row and column views of the input and output (elements); defaults are contiguous.
#[derive(Clone, Copy, Debug, Default)]
pub struct RowViews {
    /// First input element and input row stride (0 = k).
    pub x_offset: usize,
    /// Input row stride (0 = contiguous).
    pub x_stride: usize,
    /// First output element.
    pub out_offset: usize,
    /// Output row stride (0 = contiguous).
    pub out_stride: usize,
    /// Columns from `split.from` on written to the second destination instead (see [`SplitView`]).
    pub split: Option<SplitView>,
}

/// Where columns `from..n` of a linear's output go instead of `out`: row `r` (of `rows_per_batch`
/// per batch entry) to `at.offset + (r / rows_per_batch) * at.batch_stride + (r % rows_per_batch)
/// * at.row_stride` of the `out2` tensor given to [`linear_into`].
#[derive(Clone, Copy, Debug)]
pub struct SplitView {
    /// First column that goes to `out2`.
    pub from: usize,
    /// Its place in `out2`.
    pub at: Strides,
    /// Output rows per batch entry.
    pub rows_per_batch: usize,
}

/// Whether a `[n, k]` matrix may be stored interleaved on this graph's device: only the
/// 32-byte-word kernels read that layout, and the wide GEMV takes the input in chunks of
/// `GEMV_WIDE_CHUNK` (4 lanes' quads per 16-value block).
pub fn interleavable(g: &Graph, k: usize) -> bool {
    g.lanes != 0 && k.is_multiple_of(32) && k.is_multiple_of(gemv_wide_chunk(g))
}

/// Most rows the wide GEMV takes (2 rows in one pass over the weights, 3 or 4 in one pass of 4);
/// from GEMV_WIDE_MAX_ROWS + 1 rows the subgroup tiles. Measured on llvmpipe at 8 lanes (full-size
/// decode step, f16 texture weights, 1024->4096): one row 0.55 ms, 2 rows 0.68, 4 rows 0.96; the
/// 8-row tiles (which pad fewer rows to 8) 1.40-1.50 ms at 2 to 8 rows, and 8 rows in two passes
/// of 4 take 1.83.
pub const GEMV_WIDE_MAX_ROWS: usize = 4;

/// Rows per pass of the wide GEMV for `m` rows, and its define.
fn gemv_wide_rows(m: usize) -> Option<&'static str> {
    match m {
        0 | 1 => None,
        2 => Some("ROWS2"),
        _ => Some("ROWS4"),
    }
}

/// Inputs per chunk of the wide GEMV at this graph's subgroup width (k must be a multiple; with
/// X8 inputs, of twice this).
fn gemv_wide_chunk(g: &Graph) -> usize {
    const_u32_for("gemv_wide", "GEMV_WIDE_CHUNK", g.lanes_variant(&[])) as usize
}

/// Output columns of a subgroup matmul tile at this graph's subgroup width (2 per lane).
fn subgroup_tile_cols(g: &Graph) -> usize {
    const_u32_for("matmul_sg", "MMS_TN", g.lanes_variant(&[])) as usize
}

/// Records `out = act(x W^T + b) (+ residual)` for `m` rows of `x`, writing into `out`.
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn linear_into(
    g: &mut Graph,
    x: &GTensor,
    m: usize,
    w: &GpuWeight,
    bias: Option<&GTensor>,
    opts: LinearOpts,
    residual: Option<&GTensor>,
    out: &GTensor,
    out2: Option<&GTensor>,
    views: RowViews,
    kernel: LinearKernel,
) {
    let k = w.cols;
    if let Some(why) = spec_error(g, w, residual, out2, &views) {
        g.refuse("linear", why);
        return;
    }
    let gemv = kernel == LinearKernel::Auto && m == 1;
    // 2 to GEMV_WIDE_MAX_ROWS rows: the wide GEMV's multi-row form where it runs (it reads each
    // weight once for 2 or 4 rows; the subgroup tiles pad to 8).
    let rows_gemv = kernel == LinearKernel::Auto && (2..=GEMV_WIDE_MAX_ROWS).contains(&m);
    let xs = if views.x_stride == 0 { k } else { views.x_stride };
    // Before any copy of the input below, so that a refusal names the linear.
    if !g.require("linear", "input rows", Bind::read("x", &x.buf, if w.rows == 0 { 0 } else { view_end(views.x_offset, &[(m, xs)], k) })) {
        return;
    }
    let x4 = k.is_multiple_of(4) && views.x_offset.is_multiple_of(4) && xs % 4 == 0;
    // Interleaved weights are read by the 32-byte-word kernels only (which run wherever weights
    // are made so); an input that is not 4-aligned (8-aligned for the matmuls) is first copied
    // into one that is.
    if w.interleaved {
        let x8 = views.x_offset.is_multiple_of(8) && xs % 8 == 0;
        let gemv = gemv || rows_gemv;
        if !x4 || (!gemv && !x8) {
            let xc = g.temp("linear input", &[m, k]);
            let (src, dst) = (Strides { offset: views.x_offset, row_stride: xs, batch_stride: 0 }, Strides { offset: 0, row_stride: k, batch_stride: 0 });
            super::copy::copy_strided(g, x, src, &xc, dst, 1, m, k);
            return linear_into(g, &xc, m, w, bias, opts, residual, out, out2, RowViews { x_offset: 0, x_stride: k, ..views }, kernel);
        }
        let kernel = if gemv { Resolved::GemvWide } else { Resolved::MatmulSubgroup };
        return record(g, x, m, w, bias, opts, residual, out, out2, views, kernel, true);
    }
    // 32-byte weight words: rows start on 16-value blocks, the input is 4-aligned, and k is whole
    // blocks (the GEMV: whole 32-input chunks).
    let f = g.class(crate::gpu::OpClass::Linear);
    let wide_blocks = x4 && k.is_multiple_of(16) && w.stride.is_multiple_of(16) && g.int64;
    let wide_fits = wide_blocks && f.subgroups && k.is_multiple_of(gemv_wide_chunk(g));
    let kernel = match (gemv, f.subgroups, f.coalesced) {
        _ if rows_gemv && f.subgroups && f.wide && wide_fits => Resolved::GemvWide,
        (true, true, _) if f.wide && wide_fits => Resolved::GemvWide,
        (true, true, _) => Resolved::GemvSubgroup,
        (true, false, true) => Resolved::GemvCooperative,
        (true, false, false) => Resolved::GemvColumns,
        (false, true, _) => Resolved::MatmulSubgroup,
        (false, false, true) => Resolved::MatmulWorkgroup,
        (false, false, false) => Resolved::Matmul4x4,
    };
    let wide = kernel == Resolved::GemvWide || (kernel == Resolved::MatmulSubgroup && f.wide && wide_blocks);
    record(g, x, m, w, bias, opts, residual, out, out2, views, kernel, wide);
}

/// What in a linear's operands no kernel takes, if anything.
fn spec_error(g: &Graph, w: &GpuWeight, residual: Option<&GTensor>, out2: Option<&GTensor>, views: &RowViews) -> Option<String> {
    if out2.is_some() != views.split.is_some() {
        Some("a split output needs its second destination, and only it".into())
    } else if views.split.is_some() && residual.is_some() {
        Some("split outputs take no residual".into())
    } else if views.split.is_some_and(|s| s.rows_per_batch == 0 || s.rows_per_batch > u32::MAX as usize) {
        // The kernel divides by it (a u32 param).
        Some("a split output needs its rows per batch entry, 1 to u32::MAX".into())
    } else if w.interleaved && !(interleavable(g, w.cols) && w.stride == w.cols) {
        Some(format!("interleaved weights take k % 32 == 0, whole GEMV chunks and unpadded rows on this graph (k {}, stride {})", w.cols, w.stride))
    } else if w.is_texture() && !w.interleaved {
        Some("a row-major weight texture (a conv's) is not a linear layer's".into())
    } else {
        None
    }
}

/// One past the last element of the second destination that a split output of `m` rows and `n`
/// columns writes: the last row, or the last row of the entry before where that reaches further.
fn split_end(s: &SplitView, m: usize, n: usize) -> u64 {
    let cols = n.saturating_sub(s.from) as u64;
    if m == 0 || cols == 0 {
        return 0;
    }
    let rpb = s.rows_per_batch;
    let row_end = |r: usize| {
        let (b, i) = ((r / rpb) as u64, (r % rpb) as u64);
        (s.at.offset as u64).saturating_add(b.saturating_mul(s.at.batch_stride as u64)).saturating_add(i.saturating_mul(s.at.row_stride as u64)).saturating_add(cols)
    };
    let last = m - 1;
    let before = (last / rpb * rpb).checked_sub(1);
    row_end(last).max(before.map_or(0, row_end))
}

/// Records one resolved kernel (`wide`: its 32-byte-word variant).
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
fn record(g: &mut Graph, x: &GTensor, m: usize, w: &GpuWeight, bias: Option<&GTensor>, opts: LinearOpts, residual: Option<&GTensor>, out: &GTensor, out2: Option<&GTensor>, views: RowViews, kernel: Resolved, wide: bool) {
    let (n, k) = (w.rows, w.cols);
    // A split output into a texture (a KV cache, `Backend::kv_cache`) is stored whole texels at a
    // time by gemv_wide and the subgroup tiles (SPLIT_TEX); anything else writes a pass tensor
    // that is then copied in.
    let split_tex = out2.is_some_and(|d| matches!(d.buf, crate::gpu::BufRef::Texture(..)));
    if let (true, Some(s)) = (split_tex, views.split) {
        // Whole texels: a GEMV lane's 8 columns, a tile's 2 * LANES.
        let cols = if kernel == Resolved::MatmulSubgroup { subgroup_tile_cols(g).max(16) } else { 16 };
        let aligned = s.from % cols == 0 && n % cols == 0 && [s.at.offset, s.at.row_stride, s.at.batch_stride].iter().all(|v| v % 4 == 0);
        if !(aligned && matches!(kernel, Resolved::GemvWide | Resolved::MatmulSubgroup)) {
            let (rows, cols) = (s.rows_per_batch, n - s.from);
            let packed = Strides { offset: 0, row_stride: cols, batch_stride: rows * cols };
            let tail = g.temp("kv rows", &[m / rows, rows, cols]);
            record(g, x, m, w, bias, opts, residual, out, Some(&tail), RowViews { split: Some(SplitView { at: packed, ..s }), ..views }, kernel, wide);
            super::copy::copy_strided(g, &tail, packed, out2.unwrap(), s.at, m / rows, rows, cols);
            return;
        }
    }
    let xs = if views.x_stride == 0 { k } else { views.x_stride };
    let x4 = k % 4 == 0 && views.x_offset.is_multiple_of(4) && xs % 4 == 0;
    // The wide matmuls read 8-aligned input rows as 32-byte words too, and so does the wide
    // GEMV where k is whole 64-input chunks.
    let x8 = views.x_offset.is_multiple_of(8)
        && xs % 8 == 0
        && (kernel == Resolved::MatmulSubgroup || (kernel == Resolved::GemvWide && k % (2 * gemv_wide_chunk(g)) == 0));
    // A matmul on texture weights reads its input from the device's input texture, copied there
    // first: every input is read once per 16 output columns, and texture loads are what llvmpipe
    // does fast.
    let x_tex = g.texture_inputs && wide && kernel == Resolved::MatmulSubgroup && w.is_texture() && w.interleaved && x8;
    let (x_offset, xs_read) = if x_tex {
        let from = Strides { offset: views.x_offset, row_stride: xs, batch_stride: 0 };
        super::copy::copy_to_input_texture(g, x, from, m, k);
        (0, k)
    } else {
        (views.x_offset, xs)
    };
    let params = LinearParams {
        m: m as u32,
        n: n as u32,
        k: k as u32,
        w_stride4: (w.stride / 4) as u32,
        x_offset: x_offset as u32,
        x_stride: xs_read as u32,
        out_offset: views.out_offset as u32,
        out_stride: if views.out_stride == 0 { n } else { views.out_stride } as u32,
        split: views.split.map_or(n, |s| s.from) as u32,
        out2_offset: views.split.map_or(0, |s| s.at.offset) as u32,
        out2_stride: views.split.map_or(0, |s| s.at.row_stride) as u32,
        out2_rows: views.split.map_or(1, |s| s.rows_per_batch) as u32,
        out2_bstride: views.split.map_or(0, |s| s.at.batch_stride) as u32,
    };
    let wbuf = w.binding();
    // Without a bias a placeholder fills the (unread) bias binding.
    let bias_ref = bias.map(|b| b.buf.clone()).unwrap_or_else(|| g.placeholder().buf);
    let x_ref = if x_tex { &crate::gpu::BufRef::InputTexture(0) } else { &x.buf };
    // The ranges, from the params: rows 0..m of k inputs at the input view (nothing without
    // outputs), the weights' rows (clamped to the last), n biases, columns 0..split of each output
    // row at its view (the residual alike), the rest at the second destination.
    let os = if views.out_stride == 0 { n } else { views.out_stride };
    let out_end = view_end(views.out_offset, &[(m, os)], views.split.map_or(n, |s| s.from.min(n)));
    let x_end = if n == 0 { 0 } else { view_end(x_offset, &[(m, xs_read)], k) };
    let mut binds = vec![Bind::read("x", x_ref, x_end), Bind::weight("w", &wbuf, w)];
    binds.push(match bias {
        Some(_) => Bind::read("bias", &bias_ref, if m == 0 { 0 } else { n as u64 }),
        None => Bind::unused("bias", &bias_ref, Access::Read),
    });
    if let Some(r) = residual {
        binds.push(Bind::read("residual", &r.buf, out_end));
    }
    binds.push(Bind::write("out", &out.buf, out_end));
    binds.push(match (out2, views.split) {
        (Some(d), Some(s)) => Bind::write("out2", &d.buf, split_end(&s, m, n)),
        // The kernel only declares it: `out` again.
        _ => Bind::unused("out2", &out.buf, Access::Write),
    });
    let lanes = g.lanes as usize;
    let tm16 = kernel == Resolved::MatmulSubgroup && m > const_u32_for("matmul_sg", "MMS_TM", g.lanes_variant(&[])) as usize;
    let (shader, invocations) = match kernel {
        Resolved::GemvColumns => ("gemv", n.div_ceil(const_u32("gemv", "GEMV_COLS") as usize)),
        Resolved::GemvSubgroup => ("gemv_sg", n.div_ceil(const_u32("gemv_sg", "GEMV_SG_COLS") as usize)),
        Resolved::GemvWide => ("gemv_wide", n.div_ceil(const_u32("gemv_wide", "GEMV_WIDE_COLS") as usize)),
        // One workgroup per column block.
        Resolved::GemvCooperative => ("gemv_coop", n.div_ceil(const_u32("gemv_coop", "GEMV_COOP_COLS") as usize) * crate::gpu::WG as usize),
        // One workgroup per tile.
        Resolved::MatmulWorkgroup => {
            let (tm, tn) = (const_u32("matmul_wg", "MMW_TM") as usize, const_u32("matmul_wg", "MMW_TN") as usize);
            ("matmul_wg", m.div_ceil(tm) * n.div_ceil(tn) * crate::gpu::WG as usize)
        }
        // One subgroup per tile (of 16 rows past 8: TM16).
        Resolved::MatmulSubgroup => {
            let tm = const_u32_for("matmul_sg", "MMS_TM", g.lanes_variant(if tm16 { &["TM16"] } else { &[] })) as usize;
            ("matmul_sg", m.div_ceil(tm) * n.div_ceil(subgroup_tile_cols(g)) * lanes)
        }
        _ => {
            let (tm, tn) = (const_u32("matmul", "MM_TM") as usize, const_u32("matmul", "MM_TN") as usize);
            ("matmul", m.div_ceil(tm) * n.div_ceil(tn))
        }
    };
    let input = match (wide, x_tex, x8, x4) {
        (true, true, _, _) => InputRead::TextureWord8,
        (true, false, true, _) => InputRead::Word8,
        (true, false, false, _) | (false, _, _, true) => InputRead::Vec4,
        _ => InputRead::Scalar,
    };
    let words = if wide { WeightWords::Wide } else if g.int64 { WeightWords::U64 } else { WeightWords::Plain };
    let defines = WeightRead::of(w, words, input, residual.is_some()).defines();
    // The subgroup kernels are built for the graph's subgroup width.
    let defines = if super::is_subgroup_kernel(shader) { g.lanes_variant(defines) } else { defines };
    let defines = if shader == "gemv_coop" && g.subgroup_ops { with_defines(defines, &["SG_REDUCE"]) } else { defines };
    // The input ReLU and the epilogue (bias, activation, split output) are compiled in.
    let rows = if kernel == Resolved::GemvWide { gemv_wide_rows(m) } else { None };
    let fixed: Vec<&'static str> = [rows, tm16.then_some("TM16"), opts.x_relu.then_some("X_RELU"), bias.map(|_| "BIAS"), opts.act.define(), views.split.map(|_| "SPLIT"), split_tex.then_some("SPLIT_TEX")]
        .into_iter()
        .flatten()
        .collect();
    let kern = Kernel { shader, entry: "main", defines: with_defines(defines, &fixed) };
    g.dispatch("linear", format!("{shader} {m}x{k}->{n}"), kern, params.words(), &binds, groups_for(invocations));
    let whole_rows = views.out_offset == 0 && (views.out_stride == 0 || views.out_stride == n) && g.lanes != 0 && n % subgroup_tile_cols(g).max(16) == 0;
    if whole_rows && super::has_texture_output(&kern) {
        g.texture_output_capable();
    }
}

/// `act(x W^T + b) (+ residual)` for a contiguous `[m, k]` input; returns `[m, n]`.
pub fn linear(g: &mut Graph, x: &GTensor, w: &GpuWeight, bias: Option<&GTensor>, opts: LinearOpts, residual: Option<&GTensor>) -> GTensor {
    let k = *x.shape.last().unwrap();
    let m = x.numel() / k.max(1);
    let mut shape = x.shape.clone();
    *shape.last_mut().unwrap() = w.rows;
    let out = g.temp("linear", &shape);
    if k != w.cols || k == 0 {
        g.refuse("linear", format!("input has {k} features, weight expects {}", w.cols));
        return out;
    }
    linear_into(g, x, m, w, bias, opts, residual, &out, None, RowViews::default(), LinearKernel::Auto);
    out
}

/// [`linear`] of `x` `[batch, rows, k]` whose columns `split..` go into `dst` at `at` (row i of
/// batch entry b at `at.offset + b * at.batch_stride + i * at.row_stride`) in the same dispatch;
/// returns the first `split` columns, `[batch, rows, split]`.
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn linear_split(g: &mut Graph, x: &GTensor, w: &GpuWeight, bias: Option<&GTensor>, opts: LinearOpts, split: usize, dst: &GTensor, at: Strides) -> GTensor {
    let [batch, rows, k] = x.shape[..] else {
        g.refuse("linear", format!("a split output takes a [batch, rows, k] input, not {:?}", x.shape));
        return g.temp("linear", &[0]);
    };
    let out = g.temp("linear", &[batch, rows, split]);
    if k != w.cols || k == 0 || split > w.rows {
        g.refuse("linear", format!("input has {k} features, weight expects {}; split at {split} of {} columns", w.cols, w.rows));
        return out;
    }
    let views = RowViews { out_stride: split, split: Some(SplitView { from: split, at, rows_per_batch: rows }), ..Default::default() };
    linear_into(g, x, batch * rows, w, bias, opts, None, &out, Some(dst), views, LinearKernel::Auto);
    out
}
