//! VQ-VAE timings at the released configuration (width 512, codebook 512×512, synthetic
//! weights), 196 frames: encode, its BPST half, decode, and decode_batch, on the GPU (lavapipe in
//! CI) and optionally the scalar reference. `cargo bench --bench vqvae [-- --cpu] [-- --f16]`.

#[path = "../tests/model_vqvae/synthetic.rs"]
mod synthetic;

use attt2m::backend::{Backend, CpuBackend, GpuBackend};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::model::vqvae::VqVae;
use std::sync::Arc;
use std::time::Instant;

fn ms<R>(label: &str, reps: usize, mut f: impl FnMut() -> R) -> R {
    let mut out = f(); // warm: pipelines and buffer pool
    let t0 = Instant::now();
    for _ in 0..reps {
        out = f();
    }
    println!("{label:<40} {:>9.1} ms", t0.elapsed().as_secs_f64() * 1e3 / reps as f64);
    out
}

fn bench<B: Backend>(b: &mut B, name: &str, reps: usize) {
    let keys = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official/state_dict_keys.txt");
    let store = synthetic::released_vq(std::path::Path::new(keys), 7);
    let t0 = Instant::now();
    let vq = VqVae::load(b, &store).expect("load");
    println!("[{name}] {}", b.describe());
    println!("{:<40} {:>9.1} ms", "load (upload weights)", t0.elapsed().as_secs_f64() * 1e3);
    let motion = attt2m::Rng::new(11).tensor(&[196, 263], 1.0);
    let x_frames = motion.shape[0];
    ms("bpst (196 frames)", reps, || {
        let x = b.input(&motion);
        let f = vq.record_encode(b, &x, x_frames).0;
        b.read(&[&f]).expect("bpst")
    });
    let codes = ms("encode (196 frames -> 49 codes)", reps, || vq.encode(b, &motion).expect("encode"));
    ms("decode (49 codes -> 196 frames)", reps, || vq.decode(b, &codes).expect("decode"));
    ms("reconstruct (196 frames)", reps, || vq.reconstruct(b, &motion).expect("reconstruct"));
    let batch: Vec<Vec<u32>> = (0..8).map(|k| codes.iter().map(|&c| (c + k) % 512).collect()).collect();
    ms("decode_batch (8 x 49 codes)", reps, || vq.decode_batch(b, &batch).expect("decode_batch"));
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dtype = if args.iter().any(|a| a == "--f16") { WeightDType::F16 } else { WeightDType::F32 };
    let gpu = Arc::new(Gpu::new(None).expect("a GPU adapter (lavapipe in CI)"));
    bench(&mut GpuBackend::new(gpu, dtype), &format!("gpu {dtype:?}"), 3);
    if args.iter().any(|a| a == "--cpu") {
        bench(&mut CpuBackend::new(), "cpu reference", 1);
    }
}
