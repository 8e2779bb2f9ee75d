//! End-to-end timing of text to motion on synthetic weights of the released shapes: load,
//! tokenize, CLIP, per-code sampling, VQ decode and joints, for a few batch sizes, with the
//! buffer plan's peak memory.

use crate::engine::{Engine, GenerateOptions};
use crate::gpu::{Gpu, WeightDType};
use crate::io::bundle::Dataset;
use crate::io::tokenizer::ClipTokenizer;
use crate::io::weights::WeightStore;
use crate::model::sampler::SampleOptions;
use crate::Result;
use std::sync::Arc;
use std::time::Instant;

/// One end-to-end measurement.
#[derive(Clone, Debug, serde::Serialize)]
pub struct E2e {
    /// Sequences generated together.
    pub batch: usize,
    /// Weight storage.
    pub dtype: String,
    /// Bundle bytes uploaded, and the upload time (file parsing excluded: weights are in memory).
    pub load_s: f64,
    /// Tokenizer, ms.
    pub tokenize_ms: f64,
    /// CLIP text tower for the batch, ms.
    pub clip_ms: f64,
    /// Sampling steps.
    pub steps: usize,
    /// Mean time of one sampling step (one code for every sequence), ms.
    pub step_ms: f64,
    /// Each step's time after the first (which includes the prefill), ms: entry i is the step
    /// that extends every sequence from i + 1 to i + 2 codes (the END step last).
    pub step_ms_each: Vec<f64>,
    /// Mean of the first and of the last ten of `step_ms_each`: how a step's cost grows with
    /// the sequence length.
    pub step_ms_first10: f64,
    /// See `step_ms_first10`.
    pub step_ms_last10: f64,
    /// Codes per second over the batch.
    pub codes_per_s: f64,
    /// VQ decode, ms.
    pub decode_ms: f64,
    /// Joint recovery, ms.
    pub joints_ms: f64,
    /// Whole request (tokenize to joints), s.
    pub total_s: f64,
    /// Weight bytes on the device.
    pub weight_bytes: u64,
    /// KV caches and word K/V of this batch.
    pub state_bytes: u64,
    /// Largest per-pass intermediate allocation from the buffer plan.
    pub peak_intermediate_bytes: u64,
    /// Whether the next decode step was kept in flight while the host read the last one's ids.
    pub pipelined: bool,
}

/// Runs the end-to-end benchmark for each batch size; prints a table when `print`.
pub fn run(gpu: &Arc<Gpu>, f16: bool, codes: usize, batches: &[usize], print: bool) -> Result<Vec<E2e>> {
    let t = Instant::now();
    let (tensors, meta) = crate::io::synth::synth_bundle(Dataset::T2m, 1, false);
    let store = WeightStore::from_parts("synthetic (released shapes)", tensors, meta);
    let synth_s = t.elapsed().as_secs_f64();
    let dtype = if f16 { WeightDType::F16 } else { WeightDType::F32 };
    let t = Instant::now();
    let mut engine = Engine::load(crate::backend::GpuBackend::tuned(gpu.clone(), dtype)?, &store, ClipTokenizer::embedded()?)?;
    gpu.wait()?;
    let load_s = t.elapsed().as_secs_f64();
    let weight_bytes = engine.backend.persistent_bytes;
    drop(store);
    // Warm-up, as the PyTorch comparison does: pipelines are compiled (and the driver's shader
    // cache filled) on first use, which a served model pays once.
    let t = Instant::now();
    let warm = SampleOptions { seed: 1, min_tokens: 2, max_tokens: Some(2), ..Default::default() };
    engine.generate(&["warm up"], &GenerateOptions { sampling: warm, samples: 1, ..Default::default() })?;
    if print {
        println!("\nend to end, synthetic weights of the released HumanML3D shapes ({synth_s:.1} s to synthesise; a 2-code warm-up request took {:.2} s, the figures below are warm)", t.elapsed().as_secs_f64());
        println!(
            "decode steps {} (ATTT2M_PIPELINE)",
            if engine.backend.pipelined { "pipelined: the next step is in flight while the host reads the last one's ids" } else { "one at a time: each step's ids are read before the next is submitted" }
        );
        println!("{:>5} {:>4} {:>8} {:>9} {:>9} {:>6} {:>10} {:>9} {:>9} {:>9} {:>10} {:>9} {:>9} {:>12} {:>11} {:>12}", "batch", "w", "load s", "token ms", "CLIP ms", "steps", "ms/step", "first 10", "last 10", "codes/s", "decode ms", "joints ms", "total s", "weights MiB", "states MiB", "interm. MiB");
    }
    let mut out = Vec::new();
    let prompts = ["a person walks in a circle clockwise", "a man jumps forward twice", "someone waves with the right hand", "a person sits down slowly"];
    for &batch in batches {
        let texts: Vec<&str> = (0..batch).map(|i| prompts[i % prompts.len()]).collect();
        let sampling = SampleOptions { seed: 7, min_tokens: codes, max_tokens: Some(codes), ..Default::default() };
        let before = engine.backend.persistent_bytes;
        let g = engine.generate(&texts, &GenerateOptions { sampling, samples: 1, batch_size: Some(texts.len()), per_prompt: Vec::new() })?;
        let tm = &g.times;
        let step_ms = tm.sample.as_secs_f64() * 1e3 / tm.steps.max(1) as f64;
        let step_ms_each: Vec<f64> = tm.step_done.windows(2).map(|w| (w[1] - w[0]).as_secs_f64() * 1e3).collect();
        let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
        let tail = step_ms_each.len().saturating_sub(10);
        let total: f64 = [tm.tokenize, tm.clip, tm.sample, tm.decode, tm.joints].iter().map(|d| d.as_secs_f64()).sum();
        let r = E2e {
            batch,
            dtype: format!("{dtype:?}").to_lowercase(),
            load_s,
            tokenize_ms: tm.tokenize.as_secs_f64() * 1e3,
            clip_ms: tm.clip.as_secs_f64() * 1e3,
            steps: tm.steps,
            step_ms,
            step_ms_first10: mean(&step_ms_each[..step_ms_each.len().min(10)]),
            step_ms_last10: mean(&step_ms_each[tail..]),
            step_ms_each,
            codes_per_s: (batch * codes) as f64 / tm.sample.as_secs_f64(),
            decode_ms: tm.decode.as_secs_f64() * 1e3,
            joints_ms: tm.joints.as_secs_f64() * 1e3,
            total_s: total,
            weight_bytes,
            state_bytes: engine.backend.persistent_bytes - before,
            peak_intermediate_bytes: engine.backend.peak_intermediate_bytes,
            pipelined: engine.backend.pipelined,
        };
        if print {
            let mib = |b: u64| b as f64 / (1 << 20) as f64;
            println!(
                "{:>5} {:>4} {:>8.2} {:>9.1} {:>9.1} {:>6} {:>10.1} {:>9.1} {:>9.1} {:>9.2} {:>10.1} {:>9.1} {:>9.2} {:>12.1} {:>11.1} {:>12.1}",
                r.batch, r.dtype, r.load_s, r.tokenize_ms, r.clip_ms, r.steps, r.step_ms, r.step_ms_first10, r.step_ms_last10, r.codes_per_s, r.decode_ms, r.joints_ms, r.total_s,
                mib(r.weight_bytes), mib(r.state_bytes), mib(r.peak_intermediate_bytes)
            );
        }
        out.push(r);
    }
    Ok(out)
}
