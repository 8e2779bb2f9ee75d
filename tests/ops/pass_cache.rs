//! The pass cache (`gpu::pass`): a pass with the same structure as the one before reuses its
//! buffers and bind groups, with this pass's inputs and params; a pass over other buffers does not.

use crate::harness::*;
use attt2m::backend::{strides, Backend};
use attt2m::gpu::WeightDType;
use attt2m::ops::LinearOpts;
use attt2m::{Rng, Tensor};

/// `relu(x W^T + b)` then a strided select of row `row`: params differ with `row`, structure not.
fn pass<B: Backend>(b: &mut B, w: &B::W, bias: &B::T, x: &Tensor, row: usize) -> Vec<Tensor> {
    let xt = b.input(x);
    let y = b.linear(&xt, w, Some(bias), LinearOpts { act: attt2m::ops::Act::Relu, ..Default::default() }, None);
    let n = b.shape(&y)[1];
    let r = b.select(&y, strides(row * n, n, 0), 1, 1, n);
    b.read(&[&y, &r]).unwrap()
}

#[test]
fn same_structure_reuses_device_objects_with_new_inputs() {
    let mut rng = Rng::new(11);
    let (w1, w2, bias) = (rng.tensor(&[13, 7], 1.0), rng.tensor(&[13, 7], 1.0), rng.tensor(&[13], 1.0));
    let xs: Vec<Tensor> = (0..3).map(|_| rng.tensor(&[5, 7], 1.0)).collect();
    let mut c = cpu();
    let (cw1, cw2, cb) = (c.matrix("w1", &w1).unwrap(), c.matrix("w2", &w2).unwrap(), c.constant("b", &bias).unwrap());

    let _g = lock();
    let mut g = gpu_backend(WeightDType::F32);
    let (gw1, gw2, gb) = (g.matrix("w1", &w1).unwrap(), g.matrix("w2", &w2).unwrap(), g.constant("b", &bias).unwrap());
    let s0 = g.gpu.pass_cache_stats();
    for (i, x) in xs.iter().enumerate() {
        let got = pass(&mut g, &gw1, &gb, x, i);
        let want = pass(&mut c, &cw1, &cb, x, i);
        for (gt, wt) in got.iter().zip(&want) {
            assert_close(&format!("pass {i} over w1"), gt, wt, 1e-5, 1e-5);
        }
    }
    let s1 = g.gpu.pass_cache_stats();
    assert_eq!((s1.prepared - s0.prepared, s1.reused - s0.reused), (1, 2), "three passes of one structure: one prepares, two reuse");

    // Another weight buffer is another structure: prepared afresh, and it reads w2, not w1.
    let got = pass(&mut g, &gw2, &gb, &xs[0], 4);
    let want = pass(&mut c, &cw2, &cb, &xs[0], 4);
    assert_close("pass over w2", &got[0], &want[0], 1e-5, 1e-5);
    assert_close("row 4 over w2", &got[1], &want[1], 1e-5, 1e-5);
    let s2 = g.gpu.pass_cache_stats();
    assert_eq!((s2.prepared - s1.prepared, s2.reused - s1.reused), (1, 0));

    // The cached pass holds the buffers it binds (weights among them): dropping the backend
    // lets them go.
    assert!(g.gpu.has_cached_pass());
    drop((gw1, gw2, gb));
    drop(g);
    assert!(!gpu().has_cached_pass(), "a dropped backend's last pass stays cached");
}

#[test]
fn alternating_structures_each_keep_their_device_objects() {
    // A prefill and a decode step, or two contexts' steps, alternate: each structure prepares
    // once; past the cache's entries the oldest is prepared again.
    let mut rng = Rng::new(12);
    let x = rng.tensor(&[5, 7], 1.0);
    let _g = lock();
    let mut g = gpu_backend(WeightDType::F32);
    let n = attt2m::gpu::PASS_CACHE_ENTRIES;
    let ws: Vec<_> = (0..n + 1).map(|i| g.matrix(&format!("w{i}"), &rng.tensor(&[13, 7], 1.0)).unwrap()).collect();
    let bias = g.constant("b", &rng.tensor(&[13], 1.0)).unwrap();
    let s0 = g.gpu.pass_cache_stats();
    for round in 0..3 {
        for (i, w) in ws[..2].iter().enumerate() {
            pass(&mut g, w, &bias, &x, round + i);
        }
    }
    let s1 = g.gpu.pass_cache_stats();
    assert_eq!((s1.prepared - s0.prepared, s1.reused - s0.reused), (2, 4), "two structures alternating: each prepares once");
    for w in &ws[2..] {
        pass(&mut g, w, &bias, &x, 0);
    }
    pass(&mut g, &ws[1], &bias, &x, 0);
    let s2 = g.gpu.pass_cache_stats();
    assert_eq!((s2.prepared - s1.prepared, s2.reused - s1.reused), (n as u64 - 1, 1), "the newest {n} stay cached");
    pass(&mut g, &ws[0], &bias, &x, 0);
    let s3 = g.gpu.pass_cache_stats();
    assert_eq!(s3.prepared - s2.prepared, 1, "the oldest was evicted");
}
