//! Conv1d (portable and, on fixed-width subgroups, subgroup kernels): kernel 1/3/4, stride 1/2, dilation 1/3/9, padding, fused upsampling, input ReLU,
//! output ReLU, residual; odd channel counts. Tolerance: atol 1e-5 * sqrt(cin k) + rtol 1e-4.

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::ops::{Act, ConvOpts, ConvSpec};
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, x: &Tensor, w: &Tensor, bias: &Tensor, spec: ConvSpec, opts: ConvOpts, res: Option<&Tensor>) -> Tensor {
    let wt = b.conv_weight("w", w).unwrap();
    let bt = b.constant("b", bias).unwrap();
    let xt = b.input(x);
    let rt = res.map(|r| b.input(r));
    let y = b.conv1d(&xt, &wt, &bt, spec, opts, rt.as_ref());
    b.read(&[&y]).unwrap().remove(0)
}

#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
fn check(batch: usize, t: usize, cin: usize, cout: usize, spec: ConvSpec, opts: ConvOpts, with_res: bool, seed: u64) {
    let mut rng = Rng::new(seed);
    let x = rng.tensor(&[batch, t, cin], 1.0);
    let w = rng.tensor(&[cout, cin, spec.ksize], 1.0 / ((cin * spec.ksize) as f32).sqrt());
    let bias = rng.tensor(&[cout], 0.3);
    let t_out = spec.t_out(t);
    let res = with_res.then(|| rng.tensor(&[batch, t_out, cout], 1.0));
    let want = run(&mut cpu(), &x, &w, &bias, spec, opts, res.as_ref());
    let _g = lock();
    for (variant, mut b) in gpu_variants(WeightDType::F32, true, true) {
        let got = run(&mut b, &x, &w, &bias, spec, opts, res.as_ref());
        assert_close(&format!("conv {batch}x{t}x{cin}->{cout} {spec:?} {opts:?} {variant}"), &got, &want, 1e-5 * ((cin * spec.ksize) as f32).sqrt(), 1e-4);
    }
}

fn spec(ksize: usize, stride: usize, pad: usize, dil: usize, up: usize) -> ConvSpec {
    ConvSpec { ksize, stride, pad, dil, up }
}

#[test]
fn odd_shapes() {
    let relu = ConvOpts { act: Act::Relu, x_relu: false };
    let pre = ConvOpts { act: Act::None, x_relu: true };
    check(1, 1, 1, 1, spec(1, 1, 0, 1, 1), ConvOpts::default(), false, 1);
    check(1, 7, 5, 3, spec(3, 1, 1, 1, 1), relu, false, 2);
    check(2, 13, 7, 11, spec(4, 2, 1, 1, 1), ConvOpts::default(), false, 3);
    check(1, 17, 6, 5, spec(3, 1, 9, 9, 1), pre, true, 4);
    check(3, 5, 9, 6, spec(3, 1, 3, 3, 1), pre, true, 5);
    check(1, 6, 10, 7, spec(3, 1, 1, 1, 2), relu, false, 6);
    check(2, 9, 13, 13, spec(1, 1, 0, 1, 1), ConvOpts::default(), true, 7);
    check(1, 4, 263, 31, spec(3, 1, 1, 1, 1), relu, false, 8);
    // cin % 4 == 0 (vec4 input loads) and cin % 16 == 0 (32-byte weight words) in the subgroup kernel.
    check(2, 9, 12, 7, spec(3, 1, 2, 2, 1), pre, true, 9);
    check(1, 11, 16, 13, spec(3, 2, 1, 1, 2), relu, true, 10);
    check(2, 5, 48, 9, spec(4, 1, 3, 3, 1), pre, false, 11);
}

#[test]
fn model_sizes() {
    // A residual block's dilated conv at the released width, 200 frames (decoder output length / 1).
    check(1, 200, 512, 512, spec(3, 1, 9, 9, 1), ConvOpts { act: Act::Relu, x_relu: true }, false, 21);
    // The encoder's stride-2 down conv from 640 body-part features.
    check(1, 64, 640, 512, spec(4, 2, 1, 1, 1), ConvOpts::default(), false, 22);
}

#[test]
fn f16_weights() {
    // cin 10: per-element input loads; cin 32: vec4 inputs and 32-byte weight words.
    for (t, cin, cout) in [(11, 10, 9), (7, 32, 19)] {
        let mut rng = Rng::new(9);
        let sp = spec(3, 1, 1, 1, 1);
        let x = rng.tensor(&[1, t, cin], 1.0);
        let w = rng.tensor(&[cout, cin, 3], 0.2);
        let w16 = w.rounded_to_f16();
        let bias = rng.tensor(&[cout], 0.3);
        let want = run(&mut cpu(), &x, &w16, &bias, sp, ConvOpts::default(), None);
        let _g = lock();
        for (variant, mut b) in gpu_variants(WeightDType::F16, true, true) {
            let got = run(&mut b, &x, &w, &bias, sp, ConvOpts::default(), None);
            assert_close(&format!("conv f16 cin {cin} {variant}"), &got, &want, 1e-5 * (cin as f32 / 10.0).sqrt(), 1e-4);
        }
    }
}

#[test]
fn conv_weights_with_whole_blocks_go_to_textures() {
    // Where weights live in textures (llvmpipe), a conv whose input channels are whole 16-value
    // blocks keeps its weights in one and reads them with the 32-byte-word kernel, its input
    // copied into the input texture; others stay in buffers. Both must match the reference (the shape sweeps above check the values).
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F16);
    if !b.gpu.textures {
        let lavapipe = b.gpu.info.name.contains("llvmpipe") && b.gpu.info.backend == wgpu::Backend::Vulkan;
        assert!(!lavapipe || std::env::var_os("ATTT2M_TEXTURES").is_some() || std::env::var_os("ATTT2M_WIDE").is_some() || std::env::var_os("ATTT2M_INTERLEAVE").is_some(), "llvmpipe should keep weights in textures");
        return;
    }
    let mut rng = Rng::new(3);
    for (cin, texture) in [(32, true), (12, false)] {
        let w = rng.tensor(&[24, cin, 3], 0.2);
        let w = w.rounded_to_f16();
        let wt = b.conv_weight("w", &w).unwrap();
        assert_eq!(wt.is_texture(), texture, "conv weight with {cin} input channels");
        let (x, bias) = (rng.tensor(&[1, 9, cin], 1.0), rng.tensor(&[24], 0.1));
        let (xt, bt) = (b.input(&x), b.constant("b", &bias).unwrap());
        let y = b.conv1d(&xt, &wt, &bt, spec(3, 1, 1, 1, 1), ConvOpts::default(), None);
        let plan = b.describe_plan(&[&y]);
        assert_eq!(plan.contains("texture["), texture, "conv with {cin} input channels binds:\n{plan}");
        // ... and reads its input from the input texture.
        assert_eq!(plan.contains("copy to texture") && plan.contains("input texture 0["), texture, "conv with {cin} input channels:\n{plan}");
        let got = b.read(&[&y]).unwrap().remove(0);
        let mut c = cpu();
        let want = run(&mut c, &x, &w, &bias, spec(3, 1, 1, 1, 1), ConvOpts::default(), None);
        assert_close(&format!("conv cin {cin}"), &got, &want, 1e-5 * ((cin * 3) as f32).sqrt(), 1e-4);
    }
}
