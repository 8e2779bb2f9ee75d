//! 1-D temporal convolution: register-blocked (`shaders/conv1d.wgsl`), subgroup tiles
//! (`conv1d_sg.wgsl`, any fixed subgroup width) or workgroup tiles (`conv1d_wg.wgsl`, the coalesced
//! family for GPUs).

use super::uniforms::{ConvParams, Uniform};
use super::variant::{InputRead, WeightRead, WeightWords};
use super::{ConvOpts, ConvSpec, Strides};
use crate::gpu::shaders::{const_u32, const_u32_for, with_defines};
use crate::gpu::{groups_for, Bind, GTensor, GpuWeight, Graph, Kernel, WeightDType};
use crate::Result;

/// Uploads PyTorch's `[cout, cin, k]` conv weight as `[cout, k, cin4]` (cin padded to 4); into a
/// texture with `texture` where cin % 16 == 0 (rows of whole 16-value blocks, which only the
/// 32-byte-word subgroup kernel reads; see [`crate::gpu::Gpu::textures`]).
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn upload_conv_weight(gpu: &crate::gpu::Gpu, label: &str, w: &[f32], cout: usize, cin: usize, ksize: usize, dtype: WeightDType, texture: bool) -> Result<GpuWeight> {
    assert_eq!(w.len(), cout * cin * ksize);
    let cin4 = cin.next_multiple_of(4);
    let mut perm = vec![0f32; cout * ksize * cin4];
    for co in 0..cout {
        for ci in 0..cin {
            for j in 0..ksize {
                perm[(co * ksize + j) * cin4 + ci] = w[(co * cin + ci) * ksize + j];
            }
        }
    }
    let mut gw = if texture && gpu.wide && cin.is_multiple_of(16) {
        gpu.weight_texture_row_major(label, &perm, cout, ksize * cin4, dtype)?
    } else {
        gpu.weight(label, &perm, cout, ksize * cin4, dtype)?
    };
    gw.cols = ksize * cin4;
    Ok(gw)
}

/// Records a convolution of `x` (`[batch, t_in, cin]`) with a weight from [`upload_conv_weight`].
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn conv1d(g: &mut Graph, x: &GTensor, cin: usize, w: &GpuWeight, bias: &GTensor, spec: ConvSpec, opts: ConvOpts, residual: Option<&GTensor>) -> GTensor {
    let (batch, t_in) = match x.shape[..] {
        [b, t, _] => (b, t),
        _ => (0, 0),
    };
    let cin4 = cin.next_multiple_of(4);
    let cout = w.rows;
    let refusal = if x.shape.len() != 3 || x.shape[2] != cin {
        Some(format!("input {:?} is not [batch, t, {cin}]", x.shape))
    } else if [spec.ksize, spec.stride, spec.dil, spec.up].contains(&0) || [spec.ksize, spec.stride, spec.pad, spec.dil, spec.up].iter().any(|&v| v > u32::MAX as usize) {
        // The kernel divides by the upsampling (a u32 param).
        Some(format!("{spec:?}: taps, stride, dilation and upsampling must be positive, and all of them 32-bit"))
    } else if w.cols != spec.ksize * cin4 || w.interleaved {
        Some(format!("a weight of {} columns{} for {} taps of {cin} channels (row-major [cout, k, cin4])", w.cols, if w.interleaved { ", interleaved," } else { "" }, spec.ksize))
    } else if w.is_texture() && !cin.is_multiple_of(16) {
        Some(format!("texture weights take whole 16-channel blocks, not {cin} channels"))
    } else {
        None
    };
    let t_out = if refusal.is_none() { spec.t_out(t_in) } else { 0 };
    let out = g.temp("conv1d", &[batch, t_out, cout]);
    if let Some(why) = refusal {
        g.refuse("conv1d", why);
        return out;
    }
    let u = |v: usize| v as u32;
    let params = ConvParams {
        batch: u(batch), t_in: u(t_in), t_out: u(t_out), cin: u(cin), cout: u(cout), ksize: u(spec.ksize),
        stride: u(spec.stride), pad: u(spec.pad), dil: u(spec.dil), up: u(spec.up), cin4: u(cin4), w_stride4: u(w.stride / 4),
    };
    let wbuf = w.binding();
    let texture = w.is_texture();
    // On texture weights the input is read from the device's input texture, copied there first:
    // each input quad is read once per tap and 16 output channels.
    let x_tex = texture && g.texture_inputs;
    // Input rows are read within 0..t_in of each sequence (padding reads nothing), every output
    // (and residual) element once, each channel's bias. The input before its copy below.
    let outs = out.numel() as u64;
    let reads = if outs == 0 { 0 } else { (batch * t_in * cin) as u64 };
    if !g.require("conv1d", "input", Bind::read("x", &x.buf, reads)) {
        return out;
    }
    if x_tex {
        super::copy::copy_to_input_texture(g, x, Strides { offset: 0, row_stride: cin, batch_stride: 0 }, batch * t_in, cin);
    }
    let x_ref = if x_tex { &crate::gpu::BufRef::InputTexture(0) } else { &x.buf };
    let mut binds = vec![Bind::read("x", x_ref, reads), Bind::weight("w", &wbuf, w), Bind::read("bias", &bias.buf, if outs == 0 { 0 } else { cout as u64 })];
    if let Some(r) = residual {
        binds.push(Bind::read("residual", &r.buf, outs));
    }
    binds.push(Bind::write("out", &out.buf, outs));
    // Texture weights are read by the 32-byte-word subgroup kernel only (it runs wherever they
    // are made).
    let f = g.class(crate::gpu::OpClass::Conv);
    let (shader, inv) = if f.subgroups || texture {
        // One subgroup per tile.
        let (tt, tn) = (const_u32("conv1d_sg", "CVS_TT") as usize, const_u32_for("conv1d_sg", "CVS_TN", g.lanes_variant(&[])) as usize);
        ("conv1d_sg", batch * t_out.div_ceil(tt) * cout.div_ceil(tn) * g.lanes as usize)
    } else if f.coalesced {
        // One workgroup per tile.
        let (tt, tn) = (const_u32("conv1d_wg", "CVW_TT") as usize, const_u32("conv1d_wg", "CVW_TN") as usize);
        ("conv1d_wg", batch * t_out.div_ceil(tt) * cout.div_ceil(tn) * crate::gpu::WG as usize)
    } else {
        let (tt, tn) = (const_u32("conv1d", "CV_TT") as usize, const_u32("conv1d", "CV_TN") as usize);
        ("conv1d", batch * t_out.div_ceil(tt) * cout.div_ceil(tn))
    };
    // The subgroup kernel loads 4-aligned input rows in vec4s, and with cin % 16 == 0 reads the
    // weights in 32-byte words where the graph allows.
    let short = if g.int64 { WeightWords::U64 } else { WeightWords::Plain };
    let (words, input) = if texture {
        (WeightWords::Wide, if x_tex { InputRead::Texture } else { InputRead::Vec4 })
    } else if shader == "conv1d" {
        (short, InputRead::Scalar)
    } else if f.wide && g.int64 && cin.is_multiple_of(16) {
        (WeightWords::Wide, InputRead::Vec4)
    } else {
        (short, if cin.is_multiple_of(4) { InputRead::Vec4 } else { InputRead::Scalar })
    };
    let defines = WeightRead::of(w, words, input, residual.is_some()).defines();
    // The input ReLU and the activation are compiled in (defines).
    let fixed: Vec<&'static str> = [opts.x_relu.then_some("X_RELU"), opts.act.define()].into_iter().flatten().collect();
    let defines = if shader == "conv1d_sg" { g.lanes_variant(defines) } else { defines };
    let kern = Kernel { shader, entry: "main", defines: with_defines(defines, &fixed) };
    g.dispatch("conv1d", format!("{shader} {cin}->{cout} k{} d{}", spec.ksize, spec.dil), kern, params.words(), &binds, groups_for(inv));
    out
}
