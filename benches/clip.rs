//! CLIP ViT-B/32 text tower at full size (seeded synthetic weights): GPU time for 1 and 32
//! sentences with f32 and f16 weight storage, next to the scalar CPU reference for 1.
//! Run: `cargo bench --bench clip` (set `ATTT2M_ADAPTER` to pick a device).

use attt2m::backend::{CpuBackend, GpuBackend};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::io::tokenizer::ClipTokenizer;
use attt2m::model::clip::{synthetic_weights, ClipText, ClipTextConfig};
use attt2m::Tensor;
use std::sync::Arc;
use std::time::{Duration, Instant};

const SENTENCES: [&str; 4] = [
    "a person walks forward and then turns around.",
    "a man raises his left arm, then waves it quickly!",
    "someone jumps over an obstacle, lands and runs 3 steps",
    "the person crouches down and crawls",
];

fn max_abs(a: &Tensor, b: &Tensor) -> f32 {
    a.data.iter().zip(&b.data).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Median wall time of `reps` calls.
fn time<F: FnMut()>(reps: usize, mut f: F) -> Duration {
    let mut v: Vec<Duration> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .collect();
    v.sort();
    v[reps / 2]
}

fn main() {
    let c = ClipTextConfig::VIT_B_32;
    let store = synthetic_weights(&c, 7, false);
    let tok = ClipTokenizer::embedded().expect("tokenizer");
    let rows: Vec<Vec<u32>> = (0..32).map(|i| tok.encode(SENTENCES[i % SENTENCES.len()]).unwrap().0).collect();
    let one = &rows[..1];

    let mut cpu = CpuBackend::new();
    let model = ClipText::load(&mut cpu, &store).unwrap();
    let mut reference = None;
    let t_cpu = time(1, || reference = Some(model.embed(&mut cpu, one).unwrap()));
    let (ref_word, ref_sent) = reference.unwrap();
    println!("clip text ViT-B/32 (width {}, {} layers, {} heads, vocab {})", c.width, c.layers, c.heads, c.vocab);
    println!("cpu reference        1 sentence : {:>9.1} ms", t_cpu.as_secs_f64() * 1e3);

    let gpu = Arc::new(Gpu::new(None).expect("GPU adapter"));
    println!("device: {}", gpu.describe());
    for dtype in [WeightDType::F32, WeightDType::F16] {
        let mut b = GpuBackend::new(gpu.clone(), dtype);
        let t = Instant::now();
        let m = ClipText::load(&mut b, &store).unwrap();
        let t_load = t.elapsed();
        let (w, s) = m.embed(&mut b, one).unwrap(); // also builds the pipelines
        let t1 = time(3, || {
            m.embed(&mut b, one).unwrap();
        });
        let t32 = time(1, || {
            m.embed(&mut b, &rows).unwrap();
        });
        println!(
            "gpu {dtype:?}: load {:>7.1} ms ({} MB) | 1 sentence {:>8.1} ms | 32 sentences {:>9.1} ms ({:.1} ms/sentence) | {} dispatches | max |err| vs cpu: word {:.1e} sentence {:.1e}",
            t_load.as_secs_f64() * 1e3,
            b.persistent_bytes >> 20,
            t1.as_secs_f64() * 1e3,
            t32.as_secs_f64() * 1e3,
            t32.as_secs_f64() * 1e3 / 32.0,
            b.last_dispatches,
            max_abs(&w, &ref_word),
            max_abs(&s, &ref_sent),
        );
    }
}
