//! LeakyReLU(0.2) (`Act::LeakyRelu`, the T2M evaluator's activation): the standalone activation
//! kernel, and fused into the linear and conv epilogues of every kernel family, against the
//! reference. Tolerances: activation exact to atol 1e-7; linear atol 1e-5·√k + rtol 1e-4; conv
//! atol 1e-5·√(cin·k) + rtol 1e-4.

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::ops::{Act, ConvOpts, ConvSpec, LinearOpts};
use attt2m::{Rng, Tensor};

#[test]
fn standalone() {
    for (i, &n) in [1usize, 2, 63, 64, 65, 1031, 32 * 512].iter().enumerate() {
        let x = Rng::new(i as u64).tensor(&[n], 3.0);
        let want = attt2m::reference::activation::activation(&x.data, Act::LeakyRelu);
        assert!(x.data.iter().zip(&want).all(|(&v, &w)| w == if v >= 0.0 { v } else { 0.2 * v }));
        let _g = lock();
        let mut b = gpu_backend(WeightDType::F32);
        let xt = b.input(&x);
        let y = b.activation(&xt, Act::LeakyRelu);
        let got = b.read(&[&y]).unwrap().remove(0);
        assert_close(&format!("leaky_relu {n}"), &got, &Tensor::new(vec![n], want).unwrap(), 1e-7, 0.0);
    }
}

#[test]
fn fused_into_linear() {
    for (i, &(m, k, n)) in [(1, 1, 1), (1, 300, 300), (7, 13, 31), (32, 1024, 512), (6, 32, 32)].iter().enumerate() {
        let mut rng = Rng::new(10 + i as u64);
        let x = rng.tensor(&[m, k], 1.0);
        let w = rng.tensor(&[n, k], 1.0 / (k as f32).sqrt());
        let bias = rng.tensor(&[n], 0.5);
        let opts = LinearOpts { act: Act::LeakyRelu, x_relu: false };
        let mut c = cpu();
        let (wt, bt, xt) = (c.matrix("w", &w).unwrap(), c.constant("b", &bias).unwrap(), c.input(&x));
        let y = c.linear(&xt, &wt, Some(&bt), opts, None);
        let want = c.read(&[&y]).unwrap().remove(0);
        let _g = lock();
        for (variant, mut b) in gpu_variants(WeightDType::F32, true, true) {
            let (wt, bt, xt) = (b.matrix("w", &w).unwrap(), b.constant("b", &bias).unwrap(), b.input(&x));
            let y = b.linear(&xt, &wt, Some(&bt), opts, None);
            let got = b.read(&[&y]).unwrap().remove(0);
            assert_close(&format!("linear+leaky {m}x{k}->{n} {variant}"), &got, &want, 1e-5 * (k as f32).sqrt(), 1e-4);
        }
    }
}

#[test]
fn fused_into_conv() {
    // The movement encoder's convs (kernel 4, stride 2, padding 1): 196 frames of 259 channels,
    // then its hidden layer; and odd sizes.
    let spec = ConvSpec { ksize: 4, stride: 2, pad: 1, dil: 1, up: 1 };
    for (i, &(batch, t, cin, cout)) in [(1, 4, 1, 1), (2, 13, 7, 11), (3, 196, 259, 64), (2, 98, 64, 48)].iter().enumerate() {
        let mut rng = Rng::new(20 + i as u64);
        let x = rng.tensor(&[batch, t, cin], 1.0);
        let w = rng.tensor(&[cout, cin, 4], 1.0 / ((cin * 4) as f32).sqrt());
        let bias = rng.tensor(&[cout], 0.3);
        let opts = ConvOpts { act: Act::LeakyRelu, x_relu: false };
        let mut c = cpu();
        let (wt, bt, xt) = (c.conv_weight("w", &w).unwrap(), c.constant("b", &bias).unwrap(), c.input(&x));
        let y = c.conv1d(&xt, &wt, &bt, spec, opts, None);
        let want = c.read(&[&y]).unwrap().remove(0);
        let _g = lock();
        for (variant, mut b) in gpu_variants(WeightDType::F32, true, true) {
            let (wt, bt, xt) = (b.conv_weight("w", &w).unwrap(), b.constant("b", &bias).unwrap(), b.input(&x));
            let y = b.conv1d(&xt, &wt, &bt, spec, opts, None);
            let got = b.read(&[&y]).unwrap().remove(0);
            assert_close(&format!("conv+leaky {batch}x{t}x{cin}->{cout} {variant}"), &got, &want, 1e-5 * ((cin * 4) as f32).sqrt(), 1e-4);
        }
    }
}
