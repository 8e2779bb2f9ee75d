//! Codebook nearest neighbour: ids must match exactly, including first-index-on-ties.

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, x: &Tensor, cb: &Tensor) -> Vec<u32> {
    let cbt = b.codebook("cb", cb).unwrap();
    let xt = b.input(x);
    let ids = b.nearest_code(&xt, &cbt);
    b.read_ids(&ids).unwrap()
}

#[test]
fn exact_ids() {
    for (i, &(rows, dim, codes)) in [(1, 1, 1), (3, 7, 5), (16, 32, 64), (49, 512, 512), (13, 13, 97)].iter().enumerate() {
        let mut rng = Rng::new(i as u64);
        let cb = rng.tensor(&[codes, dim], 1.0);
        // Rows near codebook entries so the argmin is well separated.
        let mut x = Tensor::zeros(&[rows, dim]);
        for r in 0..rows {
            let k = rng.below(codes);
            for d in 0..dim {
                x.data[r * dim + d] = cb.data[k * dim + d] + rng.range(-0.05, 0.05);
            }
        }
        let want = run(&mut cpu(), &x, &cb);
        let _g = lock();
        let got = run(&mut gpu_backend(WeightDType::F32), &x, &cb);
        assert_eq!(got, want, "codebook {rows}x{dim} of {codes}");
    }
}

#[test]
fn every_entry_of_a_released_size_codebook_finds_itself() {
    // 512 x 512: a per-row loop over codes x dim would pass llvmpipe's 65535-iteration loop cap.
    let cb = Rng::new(77).tensor(&[512, 512], 1.0);
    let _g = lock();
    let got = run(&mut gpu_backend(WeightDType::F32), &cb, &cb);
    assert_eq!(got, (0..512).collect::<Vec<u32>>());
}

#[test]
fn ties_take_the_first_index() {
    let cb = Tensor::new(vec![4, 2], vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0]).unwrap();
    let x = Tensor::new(vec![2, 2], vec![0.5, 0.5, 0.0, 2.0]).unwrap();
    let want = run(&mut cpu(), &x, &cb);
    assert_eq!(want, vec![0, 1]);
    let _g = lock();
    assert_eq!(run(&mut gpu_backend(WeightDType::F32), &x, &cb), want);
}

/// Rows far from every code (distances close together) at the released size and past it: one
/// invocation scanning 512 x 512 used to cross llvmpipe's 65535-iteration loop limiter.
#[test]
fn released_size_with_close_distances() {
    for (i, &(rows, dim, codes)) in [(49, 512, 512), (5, 512, 1024), (3, 1024, 1024), (2, 3, 130)].iter().enumerate() {
        let mut rng = Rng::new(100 + i as u64);
        let cb = rng.tensor(&[codes, dim], 0.5);
        let x = rng.tensor(&[rows, dim], 0.5);
        let want = run(&mut cpu(), &x, &cb);
        let _g = lock();
        let got = run(&mut gpu_backend(WeightDType::F32), &x, &cb);
        assert_eq!(got, want, "codebook {rows}x{dim} of {codes}");
    }
}

/// Equal codes scanned by different invocations of the workgroup: the first index still wins.
#[test]
fn ties_across_invocations_take_the_first_index() {
    let (dim, codes) = (8, 200);
    let mut rng = Rng::new(9);
    let mut cb = rng.tensor(&[codes, dim], 1.0);
    let target: Vec<f32> = (0..dim).map(|d| d as f32 * 0.1).collect();
    for k in [70, 134, 6, 199] {
        cb.data[k * dim..(k + 1) * dim].copy_from_slice(&target);
    }
    let x = Tensor::new(vec![1, dim], target).unwrap();
    let want = run(&mut cpu(), &x, &cb);
    assert_eq!(want, vec![6]);
    let _g = lock();
    assert_eq!(run(&mut gpu_backend(WeightDType::F32), &x, &cb), want);
}
