//! Elementwise: axpby with broadcast, activations, softmax. Tolerance: atol 1e-6 + rtol 1e-5.

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::ops::Act;
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, a: &Tensor, bb: &Tensor, act: Act) -> Vec<Tensor> {
    let at = b.input(a);
    let bt = b.input(bb);
    let s = b.axpby(&at, &bt, 11.3137, 1.0);
    let y = b.activation(&at, act);
    let sm = b.softmax(&at);
    b.read(&[&s, &y, &sm]).unwrap()
}

#[test]
fn shapes_and_activations() {
    let acts = [Act::None, Act::Relu, Act::Gelu, Act::QuickGelu];
    for (i, &(rows, c, b_rows)) in [(1, 1, 1), (23, 128, 23), (6, 23 * 128, 1), (7, 513, 7), (3, 5, 1)].iter().enumerate() {
        let mut rng = Rng::new(i as u64);
        let a = rng.tensor(&[rows, c], 4.0);
        let b = rng.tensor(&[b_rows, c], 1.0);
        let want = run(&mut cpu(), &a, &b, acts[i % 4]);
        let _g = lock();
        let got = run(&mut gpu_backend(WeightDType::F32), &a, &b, acts[i % 4]);
        for (j, name) in ["axpby", "activation", "softmax"].iter().enumerate() {
            assert_close(&format!("{name} {rows}x{c}"), &got[j], &want[j], 1e-6, 1e-5);
        }
    }
}

#[test]
fn gelu_is_exact_erf() {
    // Against torch.nn.functional.gelu values (exact erf form).
    let x = Tensor::new(vec![5], vec![-3.0, -1.0, 0.0, 0.5, 2.0]).unwrap();
    let torch = [-0.0040496886, -0.15865526, 0.0, 0.34573123, 1.9544997];
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    let xt = b.input(&x);
    let y = b.activation(&xt, Act::Gelu);
    let got = b.read(&[&y]).unwrap().remove(0);
    for (g, t) in got.data.iter().zip(torch) {
        assert!((g - t).abs() < 2e-7, "gelu {g} vs torch {t}");
    }
}
