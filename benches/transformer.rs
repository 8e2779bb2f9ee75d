//! Milliseconds per generated code at the released size (embed 1024, 9+9 blocks, 2 cross, 513
//! classes, 16 heads; seeded random weights), batch 1 and 8, f32 and f16 GPU weights, next to
//! the scalar CPU reference for a couple of steps. `ATTT2M_BENCH_STEPS` sets the codes per run
//! (default 8), `ATTT2M_ADAPTER` the adapter.

use attt2m::backend::{Backend, CpuBackend, GpuBackend};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::io::weights::WeightStore;
use attt2m::model::sampler::{generate, SampleOptions};
use attt2m::model::transformer::synthetic::{synthetic_transformer, transformer_shapes};
use attt2m::model::transformer::{Conditioning, Transformer};
use attt2m::{Rng, Tensor};
use std::sync::Arc;
use std::time::Instant;

fn conds(batch: usize) -> Vec<(Tensor, Tensor)> {
    let mut rng = Rng::new(9);
    (0..batch).map(|_| (rng.tensor(&[77, 512], 1.0), rng.tensor(&[512], 1.0))).collect()
}

/// Times prefill and `steps` cached steps by hand (ms each, logits of every step returned).
fn decode_steps<B: Backend>(b: &mut B, t: &Transformer<B>, batch: usize, steps: usize) -> (f64, Vec<f64>, Vec<Tensor>) {
    let c = conds(batch);
    let mut w = Vec::new();
    let mut s = Vec::new();
    for (wi, si) in &c {
        w.extend_from_slice(&wi.data);
        s.extend_from_slice(&si.data);
    }
    let (w, s) = (Tensor::new(vec![batch, 77, 512], w).unwrap(), Tensor::new(vec![batch, 512], s).unwrap());
    let mut dec = t.decoder(b, batch, 77).unwrap();
    let t0 = Instant::now();
    let (wt, st) = (b.input(&w), b.input(&s));
    let l = dec.prefill(b, t, &Conditioning { word: &wt, sentence: &st }, &[], false).unwrap();
    let mut logits = vec![b.read(&[&l]).unwrap().remove(0)];
    let prefill = t0.elapsed().as_secs_f64() * 1e3;
    let mut times = Vec::new();
    for i in 0..steps {
        let ids: Vec<u32> = (0..batch).map(|r| ((i * 37 + r * 11) % 512) as u32).collect();
        let t1 = Instant::now();
        let l = dec.step(b, t, &ids).unwrap();
        logits.push(b.read(&[&l]).unwrap().remove(0));
        times.push(t1.elapsed().as_secs_f64() * 1e3);
    }
    (prefill, times, logits)
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    let steps: usize = std::env::var("ATTT2M_BENCH_STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(8).max(2);
    let listing = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official/state_dict_keys.txt")).unwrap();
    let store: WeightStore = synthetic_transformer(&transformer_shapes(&listing).unwrap(), 16, 7);
    let gpu = Arc::new(Gpu::new(None).unwrap_or_else(|e| panic!("{e}")));
    println!("adapter: {}", gpu.describe());
    println!("full-size transformer, {steps} codes per run; ms per code = median cached step (one pass + one id readback)");
    let mut reference_logits = None;
    for dtype in [WeightDType::F32, WeightDType::F16] {
        let b = &mut GpuBackend::new(gpu.clone(), dtype);
        let t0 = Instant::now();
        let t = Transformer::load(b, &store).unwrap();
        println!("{dtype:?}: load {:.1} s, {:.0} MiB on the device", t0.elapsed().as_secs_f64(), b.persistent_bytes as f64 / 1048576.0);
        for batch in [1, 8] {
            // Warm the pipelines once, then measure.
            decode_steps(b, &t, batch, 1);
            let (prefill, times, logits) = decode_steps(b, &t, batch, steps);
            if batch == 1 && dtype == WeightDType::F32 {
                reference_logits = Some(logits);
            }
            let opts = SampleOptions { greedy: true, min_tokens: steps, max_tokens: Some(steps), ..Default::default() };
            let t1 = Instant::now();
            let ids = generate(b, &t, &conds(batch), &opts).unwrap();
            let gen = t1.elapsed().as_secs_f64() * 1e3;
            assert!(ids.iter().all(|s| s.len() == steps));
            println!(
                "  gpu {dtype:?} batch {batch}: prefill {prefill:.0} ms, step median {:.0} ms ({:.1} ms per code per sequence), generate {steps} codes {gen:.0} ms = {:.0} ms per code, {} dispatches per step",
                median(&times),
                median(&times) / batch as f64,
                gen / steps as f64,
                b.last_dispatches
            );
        }
    }
    let cpu_steps = 2;
    let b = &mut CpuBackend::new();
    let t = Transformer::load(b, &store).unwrap();
    let (prefill, times, logits) = decode_steps(b, &t, 1, cpu_steps);
    let gpu_logits = reference_logits.unwrap();
    let diff = logits
        .iter()
        .zip(&gpu_logits)
        .flat_map(|(a, g)| a.data.iter().zip(&g.data).map(|(x, y)| (x - y).abs()))
        .fold(0f32, f32::max);
    println!(
        "  cpu reference batch 1: prefill {prefill:.0} ms, step median {:.0} ms; max |gpu f32 - cpu| over {} passes {diff:.2e}",
        median(&times),
        cpu_steps + 1
    );
}
