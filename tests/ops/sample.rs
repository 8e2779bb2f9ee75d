//! Sampling: the GPU and the reference draw the same id for the same seed and logits (greedy,
//! multinomial, temperature, top-k, masked END), and the draws follow the softmax (chi-square).

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::ops::SampleSpec;
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, logits: &Tensor, rows: usize, vocab: usize, specs: &[SampleSpec]) -> Vec<Vec<u32>> {
    let lt = b.input(logits);
    let outs: Vec<B::T> = specs.iter().map(|s| b.sample(&lt, rows, vocab, 0, vocab, s)).collect();
    let refs: Vec<&B::T> = outs.iter().collect();
    b.fetch(&[], &refs).unwrap().1
}

fn spec(seed: u64, step: u32) -> SampleSpec {
    SampleSpec { greedy: false, seed, step, temperature: 1.0, top_k: 0, mask_id: None, first_row: 0 }
}

#[test]
fn gpu_and_reference_draw_the_same_ids() {
    let (rows, vocab) = (8, 513);
    let mut rng = Rng::new(3);
    let logits = rng.tensor(&[rows, vocab], 3.0);
    let mut specs = vec![SampleSpec { greedy: true, ..spec(0, 0) }];
    for i in 0..40u64 {
        let mut s = spec(i * 7919 + (i << 40), i as u32);
        s.temperature = [1.0, 0.7, 1.5][i as usize % 3];
        s.top_k = [0, 1, 5, 50, 200, 512][i as usize % 6];
        s.mask_id = if i % 2 == 0 { Some(512) } else { None };
        specs.push(s);
    }
    let want = run(&mut cpu(), &logits, rows, vocab, &specs);
    let _g = lock();
    let got = run(&mut gpu_backend(WeightDType::F32), &logits, rows, vocab, &specs);
    assert_eq!(got, want);
    // Masked END never appears; top-1 equals greedy.
    for (s, ids) in specs.iter().zip(&want) {
        if s.mask_id == Some(512) {
            assert!(ids.iter().all(|&i| i != 512));
        }
        if s.top_k == 1 {
            assert_eq!(ids, &want[0]);
        }
    }
}

#[test]
fn multinomial_follows_the_softmax() {
    // 4096 seeded draws from a fixed 6-class row, chi-square against softmax probabilities.
    let logits = Tensor::new(vec![1, 6], vec![0.5, -1.0, 2.0, 0.0, 1.0, -0.5]).unwrap();
    let m = logits.data.iter().cloned().fold(f32::MIN, f32::max);
    let z: f32 = logits.data.iter().map(|l| (l - m).exp()).sum();
    let probs: Vec<f64> = logits.data.iter().map(|l| ((l - m).exp() / z) as f64).collect();
    let specs: Vec<SampleSpec> = (0..4096).map(|i| spec(12345, i)).collect();
    let _g = lock();
    let got = run(&mut gpu_backend(WeightDType::F32), &logits, 1, 6, &specs);
    let mut counts = [0f64; 6];
    for ids in &got {
        counts[ids[0] as usize] += 1.0;
    }
    let n = specs.len() as f64;
    let chi2: f64 = counts.iter().zip(&probs).map(|(c, p)| (c - n * p).powi(2) / (n * p)).sum();
    // 5 degrees of freedom: P(chi2 > 20.5) = 0.001.
    assert!(chi2 < 20.5, "chi-square {chi2} with counts {counts:?}, probs {probs:?}");
}

#[test]
fn draws_follow_request_rows_so_chunks_draw_as_one_batch() {
    // Rows 3..8 of a batch, sampled as their own batch with first_row 3, draw what they drew in
    // the whole batch (GPU and reference alike).
    let (rows, vocab, first) = (8, 97, 3);
    let logits = Rng::new(11).tensor(&[rows, vocab], 3.0);
    let tail = Tensor::new(vec![rows - first, vocab], logits.data[first * vocab..].to_vec()).unwrap();
    let specs: Vec<SampleSpec> = (0..16).map(|i| spec(99 + i, i as u32)).collect();
    let shifted: Vec<SampleSpec> = specs.iter().map(|s| SampleSpec { first_row: first as u32, ..*s }).collect();
    let whole = run(&mut cpu(), &logits, rows, vocab, &specs);
    let part = run(&mut cpu(), &tail, rows - first, vocab, &shifted);
    let _g = lock();
    let part_gpu = run(&mut gpu_backend(WeightDType::F32), &tail, rows - first, vocab, &shifted);
    let unshifted = run(&mut cpu(), &tail, rows - first, vocab, &specs);
    for (w, p) in whole.iter().zip(&part) {
        assert_eq!(&w[first..], &p[..]);
    }
    assert_eq!(part_gpu, part);
    assert_ne!(unshifted, part, "first_row changes the streams");
}
