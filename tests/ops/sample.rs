//! Sampling: the GPU and the reference draw the same id for the same seed and logits (greedy,
//! multinomial, temperature, top-k, masked END), and the draws follow the softmax (chi-square).

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::ops::{RowDraw, SampleSpec};
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, logits: &Tensor, rows: usize, vocab: usize, specs: &[SampleSpec]) -> Vec<Vec<u32>> {
    let lt = b.input(logits);
    let outs: Vec<B::T> = specs.iter().map(|s| b.sample(&lt, rows, vocab, 0, vocab, s)).collect();
    let refs: Vec<&B::T> = outs.iter().collect();
    b.fetch(&[], &refs).unwrap().1
}

/// Every row drawing like `draw` (row r on stream r).
fn uniform(rows: usize, draw: RowDraw, step: u32, mask_id: Option<u32>) -> SampleSpec {
    SampleSpec::same(rows, draw, step, mask_id)
}


#[test]
fn gpu_and_reference_draw_the_same_ids() {
    let (rows, vocab) = (8, 513);
    let mut rng = Rng::new(3);
    let logits = rng.tensor(&[rows, vocab], 3.0);
    let mut specs = vec![uniform(rows, RowDraw { greedy: true, ..RowDraw::default() }, 0, None)];
    for i in 0..40u64 {
        let draw = RowDraw {
            seed: i * 7919 + (i << 40),
            temperature: [1.0, 0.7, 1.5][i as usize % 3],
            top_k: [0, 1, 5, 50, 200, 512][i as usize % 6],
            min_tokens: if i % 2 == 0 { u32::MAX } else { 0 },
            ..RowDraw::default()
        };
        specs.push(uniform(rows, draw, i as u32, Some(512)));
    }
    let want = run(&mut cpu(), &logits, rows, vocab, &specs);
    let _g = lock();
    let got = run(&mut gpu_backend(WeightDType::F32), &logits, rows, vocab, &specs);
    assert_eq!(got, want);
    // Masked END never appears; top-1 equals greedy.
    for (s, ids) in specs.iter().zip(&want) {
        if s.rows[0].min_tokens > s.step {
            assert!(ids.iter().all(|&i| i != 512));
        }
        if s.rows[0].top_k == 1 {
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
    let specs: Vec<SampleSpec> = (0..4096).map(|i| uniform(1, RowDraw { seed: 12345, ..RowDraw::default() }, i, None)).collect();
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
fn each_row_draws_by_its_own_options_at_any_row() {
    // Rows with different seeds, streams, temperatures, top-k, greedy and minimum lengths in one
    // batch: the GPU draws what the reference draws, and a row moved to another batch position
    // (with its draw) draws the same id.
    let (rows, vocab) = (7, 97);
    let logits = Rng::new(11).tensor(&[rows, vocab], 3.0);
    let draws: Vec<RowDraw> = (0..rows)
        .map(|r| RowDraw {
            greedy: r == 3,
            seed: 1000 + (r as u64 % 3),
            stream: (r as u32 * 7) % 4,
            temperature: [1.0, 0.5, 2.0][r % 3],
            top_k: [0, 3, 40][r % 3],
            min_tokens: [0, 5, 100][r % 3],
        })
        .collect();
    let specs: Vec<SampleSpec> = (0..16).map(|step| SampleSpec { step, mask_id: Some(0), rows: draws.clone() }).collect();
    let want = run(&mut cpu(), &logits, rows, vocab, &specs);
    // Reversed rows: logits and draws together.
    let rev_logits = Tensor::new(vec![rows, vocab], (0..rows).rev().flat_map(|r| logits.data[r * vocab..(r + 1) * vocab].to_vec()).collect()).unwrap();
    let rev_specs: Vec<SampleSpec> = specs.iter().map(|s| SampleSpec { rows: s.rows.iter().rev().copied().collect(), ..s.clone() }).collect();
    let rev = run(&mut cpu(), &rev_logits, rows, vocab, &rev_specs);
    for (w, r) in want.iter().zip(&rev) {
        assert_eq!(w.iter().rev().copied().collect::<Vec<_>>(), *r);
    }
    for (s, ids) in specs.iter().zip(&want) {
        for (r, &id) in ids.iter().enumerate() {
            if s.step < draws[r].min_tokens {
                assert_ne!(id, 0, "masked below the row's minimum");
            }
        }
    }
    let _g = lock();
    let mut gpu = gpu_backend(WeightDType::F32);
    assert_eq!(run(&mut gpu, &logits, rows, vocab, &specs), want);
    assert_eq!(run(&mut gpu, &rev_logits, rows, vocab, &rev_specs), rev);
}

/// A row with a NaN or +inf logit gets `NON_FINITE_ID` from the kernel and the reference alike,
/// greedy or drawn, wherever the value sits (END's masked slot too); -inf is a ruled-out class.
#[test]
fn non_finite_logits_are_flagged_not_drawn() {
    use attt2m::ops::NON_FINITE_ID;
    assert_eq!(attt2m::gpu::shaders::const_u32("common", "NON_FINITE_ID"), NON_FINITE_ID, "one value in the kernels (common.wgsl) and the host");
    assert_eq!(NON_FINITE_ID as f32 as u32, NON_FINITE_ID, "exact in the CPU backend's f32 ids");
    let (rows, vocab) = (6, 37);
    let mut logits = Rng::new(9).tensor(&[rows, vocab], 2.0);
    logits.data[vocab + 5] = f32::NAN;
    logits.data[2 * vocab + 36] = f32::INFINITY;
    logits.data[3 * vocab + 36] = f32::NAN; // the masked END slot
    for i in 0..vocab - 1 {
        logits.data[4 * vocab + i] = f32::NEG_INFINITY; // only END is left
    }
    logits.data[5 * vocab + 3] = -f32::NAN;
    let specs: Vec<SampleSpec> = [true, false]
        .into_iter()
        .map(|greedy| uniform(rows, RowDraw { greedy, seed: 5, top_k: if greedy { 0 } else { 4 }, min_tokens: 1, ..RowDraw::default() }, 0, Some(36)))
        .collect();
    let want = run(&mut cpu(), &logits, rows, vocab, &specs);
    for ids in &want {
        assert_eq!([ids[1], ids[2], ids[3], ids[5]], [NON_FINITE_ID; 4], "{ids:?}");
        assert!(ids[0] < vocab as u32 && ids[4] < vocab as u32, "{ids:?}");
    }
    let _g = lock();
    assert_eq!(run(&mut gpu_backend(WeightDType::F32), &logits, rows, vocab, &specs), want);
}
