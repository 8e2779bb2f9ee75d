//! LayerNorm: one invocation per row, one subgroup per row (fixed-width subgroups; in 32-byte words where
//! rows are 8-aligned and shaders have 64-bit integers) and one workgroup per row (coalesced
//! family). Tolerance: atol 1e-5 + rtol 1e-5.

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, x: &Tensor, g: &Tensor, bt: &Tensor) -> Tensor {
    let (g, bt) = (b.constant("g", g).unwrap(), b.constant("b", bt).unwrap());
    let xt = b.input(x);
    let y = b.layernorm(&xt, &g, &bt, 1e-5);
    b.read(&[&y]).unwrap().remove(0)
}

#[test]
fn shapes() {
    for (i, &(rows, c)) in [(1, 1), (1, 7), (3, 128), (28, 128), (77, 512), (5, 1024), (13, 1023), (2, 67), (3, 100), (9, 36), (1, 4)].iter().enumerate() {
        let mut rng = Rng::new(i as u64);
        let mut x = rng.tensor(&[rows, c], 2.0);
        for v in &mut x.data {
            *v += 3.0; // an offset mean exercises the two-pass variance
        }
        let g = rng.tensor(&[c], 1.0);
        let bt = rng.tensor(&[c], 1.0);
        let want = run(&mut cpu(), &x, &g, &bt);
        let _l = lock();
        // With the 32-byte-word variants too (LN_X8, where rows are 8-aligned).
        for (variant, mut b) in gpu_variants(WeightDType::F32, true, true) {
            let got = run(&mut b, &x, &g, &bt);
            assert_close(&format!("layernorm {rows}x{c} {variant}"), &got, &want, 1e-5, 1e-5);
        }
    }
}
