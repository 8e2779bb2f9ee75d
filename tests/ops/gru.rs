//! GRU recurrence (`shaders/gru.wgsl`): one step of one direction over packed sequences, against
//! `reference::gru::gru_cell`, over batch sizes 1, primes and the evaluator's 32/64, hidden sizes
//! 1, primes, non-multiples of the 64-invocation workgroup and the released 512/1024, both
//! directions, steps before, at and past a sequence's end. Tolerance: atol 2e-6 + rtol 1e-5.
//! Then a whole bidirectional layer (`model::evaluator::gru::BiGru`: linears + steps) against the
//! plain f64 `reference::gru::bigru`: atol 1e-5 + rtol 1e-4.

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::io::weights::{StoredTensor, WeightStore};
use attt2m::model::evaluator::gru::BiGru;
use attt2m::reference::gru::{bigru, GruWeights};
use attt2m::{Rng, Tensor};
use std::collections::BTreeMap;

#[allow(clippy::too_many_arguments)] // one case: operands and spec
fn run_cell<B: Backend>(b: &mut B, gi: &Tensor, gh: &Tensor, h: &Tensor, lens: &[u32], step: usize, reverse: bool) -> Tensor {
    let (git, ght, ht) = (b.input(gi), b.input(gh), b.input(h));
    let lt = b.input_ids(lens);
    let y = b.gru_cell(&git, &ght, &ht, &lt, step, reverse);
    b.read(&[&y]).unwrap().remove(0)
}

fn check_cell(batch: usize, t_len: usize, hidden: usize, seed: u64) {
    let mut rng = Rng::new(seed);
    let gi = rng.tensor(&[batch, t_len, 3 * hidden], 3.0);
    let gh = rng.tensor(&[batch, 3 * hidden], 3.0);
    let h = rng.tensor(&[batch, hidden], 1.0);
    // Lengths 1..=t_len, any order (the motion encoder's are not sorted).
    let lens: Vec<u32> = (0..batch).map(|_| 1 + rng.below(t_len) as u32).collect();
    let max = *lens.iter().max().unwrap() as usize;
    let _g = lock();
    for step in [0, max / 2, max.saturating_sub(1), max] {
        for reverse in [false, true] {
            let want = run_cell(&mut cpu(), &gi, &gh, &h, &lens, step, reverse);
            let got = run_cell(&mut gpu_backend(WeightDType::F32), &gi, &gh, &h, &lens, step, reverse);
            assert_close(&format!("gru_cell b{batch} t{t_len} h{hidden} step {step} reverse {reverse}"), &got, &want, 2e-6, 1e-5);
        }
    }
    // Past every length the state is carried unchanged.
    let got = run_cell(&mut gpu_backend(WeightDType::F32), &gi, &gh, &h, &lens, max, false);
    assert_eq!(got.data, h.data, "state past the end");
}

#[test]
fn cell_shapes() {
    for (i, &(batch, t_len, hidden)) in [(1, 1, 1), (1, 5, 7), (3, 2, 13), (7, 11, 64), (5, 3, 65), (13, 22, 97), (32, 22, 512), (64, 49, 1024)].iter().enumerate() {
        check_cell(batch, t_len, hidden, i as u64);
    }
}

/// A random bidirectional GRU in PyTorch's names under `gru.` with its `hidden` state.
fn gru_store(input: usize, hidden: usize, rng: &mut Rng) -> WeightStore {
    let s = 1.0 / (hidden as f32).sqrt();
    let mut t = BTreeMap::new();
    let mut put = |name: String, shape: &[usize], scale: f32, rng: &mut Rng| {
        let v = rng.tensor(shape, scale);
        t.insert(name, StoredTensor::from_f32(shape, &v.data));
    };
    for sfx in ["", "_reverse"] {
        put(format!("gru.weight_ih_l0{sfx}"), &[3 * hidden, input], s, rng);
        put(format!("gru.weight_hh_l0{sfx}"), &[3 * hidden, hidden], s, rng);
        put(format!("gru.bias_ih_l0{sfx}"), &[3 * hidden], s, rng);
        put(format!("gru.bias_hh_l0{sfx}"), &[3 * hidden], s, rng);
    }
    put("hidden".into(), &[2, 1, hidden], 1.0, rng);
    WeightStore::from_parts("random-gru", t, BTreeMap::new())
}

fn run_bigru<B: Backend>(b: &mut B, store: &WeightStore, x: &Tensor, lens: &[usize]) -> Tensor {
    let g = BiGru::load(b, store, "").unwrap();
    let xt = b.input(x);
    let [f, r] = g.forward(b, &xt, lens).unwrap();
    let got = b.read(&[&f, &r]).unwrap();
    let (batch, h) = (lens.len(), g.hidden);
    let data = (0..batch).flat_map(|i| got[0].data[i * h..(i + 1) * h].iter().chain(&got[1].data[i * h..(i + 1) * h]).copied().collect::<Vec<_>>()).collect();
    Tensor::new(vec![batch, 2 * h], data).unwrap()
}

fn check_bigru(batch: usize, t_len: usize, input: usize, hidden: usize, seed: u64) {
    let mut rng = Rng::new(seed);
    let store = gru_store(input, hidden, &mut rng);
    let x = rng.tensor(&[batch, t_len, input], 1.0);
    let lens: Vec<usize> = (0..batch).map(|i| if i == 0 { t_len } else { 1 + rng.below(t_len) }).collect();
    let f = |n: &str| store.f32(n).unwrap().data;
    let (h0, w) = (f("hidden"), ["", "_reverse"].map(|s| [f(&format!("gru.weight_ih_l0{s}")), f(&format!("gru.weight_hh_l0{s}")), f(&format!("gru.bias_ih_l0{s}")), f(&format!("gru.bias_hh_l0{s}"))]));
    let dirs: Vec<GruWeights> = (0..2).map(|d| GruWeights { w_ih: &w[d][0], w_hh: &w[d][1], b_ih: &w[d][2], b_hh: &w[d][3], h0: &h0[d * hidden..(d + 1) * hidden] }).collect();
    let want = Tensor::new(vec![batch, 2 * hidden], bigru(&x.data, batch, t_len, input, hidden, &lens, [&dirs[0], &dirs[1]])).unwrap();
    let on_cpu = run_bigru(&mut cpu(), &store, &x, &lens);
    assert_close(&format!("bigru b{batch} t{t_len} {input}->{hidden} cpu backend"), &on_cpu, &want, 1e-5, 1e-4);
    let _g = lock();
    for (variant, mut b) in gpu_variants(WeightDType::F32, true, false) {
        let got = run_bigru(&mut b, &store, &x, &lens);
        assert_close(&format!("bigru b{batch} t{t_len} {input}->{hidden} {variant}"), &got, &want, 1e-5, 1e-4);
    }
}

#[test]
fn bidirectional_layer() {
    check_bigru(1, 1, 1, 1, 1);
    check_bigru(3, 7, 5, 13, 2);
    check_bigru(5, 22, 24, 67, 3);
    check_bigru(33, 9, 32, 48, 4);
    // The released text encoder's size (hidden 512) over captions of up to 22 tokens.
    check_bigru(4, 22, 512, 512, 5);
}
