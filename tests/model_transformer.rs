//! The global-local transformer against the official PyTorch goldens (`trans` fixture, small
//! config: embed 128, 4 heads, 2+2 blocks, 2 cross blocks, 64 codes) on both backends, the
//! cached decoder against full recompute, batched generation, and a full-size synthetic check.

#[path = "ops/harness.rs"]
mod harness;

use attt2m::backend::Backend;
use attt2m::gpu::{KernelFamily, WeightDType};
use attt2m::io::weights::WeightStore;
use attt2m::model::sampler::{generate, generate_timed, SampleOptions};
use attt2m::model::transformer::synthetic::{synthetic_transformer, transformer_shapes};
use attt2m::model::transformer::{config::sinusoidal_table, Conditioning, Transformer};
use attt2m::{Rng, Tensor};
use harness::*;
use std::path::Path;
use std::time::Duration;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official");

struct Fixture {
    weights: WeightStore,
    word: Tensor,
    sentence: Tensor,
    idxs: Vec<u32>,
    logits: Tensor,
    logits_empty: Tensor,
    greedy: Vec<u32>,
}

fn fixture() -> Fixture {
    let weights = WeightStore::open(&Path::new(DIR).join("trans.weights.safetensors")).unwrap();
    let io = WeightStore::open(&Path::new(DIR).join("trans.io.safetensors")).unwrap();
    let ids = |n: &str| io.i32s(n).unwrap().1.into_iter().map(|v| v as u32).collect::<Vec<u32>>();
    Fixture {
        word: io.f32("word_emb").unwrap(),
        sentence: io.f32("clip_feature").unwrap(),
        idxs: ids("idxs"),
        logits: io.f32("logits").unwrap(),
        logits_empty: io.f32("logits_empty_prefix").unwrap(),
        greedy: ids("greedy_ids"),
        weights,
    }
}

fn row(t: &Tensor, r: usize) -> Tensor {
    let v = *t.shape.last().unwrap();
    Tensor { shape: vec![v], data: t.data[r * v..(r + 1) * v].to_vec() }
}

/// Logits of the fixture prefix three ways: full recompute, one cached prefill of all rows,
/// and prefill + one cached step per code. Returns the worst error of each against the golden.
fn check_logits<B: Backend>(b: &mut B, f: &Fixture, label: &str) -> [f32; 3] {
    let t = Transformer::load(b, &f.weights).unwrap();
    let k = f.idxs.len();
    let full = t.forward_full(b, &f.word, &f.sentence, &f.idxs).unwrap();
    assert_close(&format!("{label} full"), &full, &f.logits, 1e-4, 0.0);
    let empty = t.forward_full(b, &f.word, &f.sentence, &[]).unwrap();
    assert_close(&format!("{label} empty prefix"), &empty, &f.logits_empty, 1e-4, 0.0);

    let mut dec = t.decoder(b, 1, 77).unwrap();
    let (w, s) = (b.input(&f.word), b.input(&f.sentence));
    let l = dec.prefill(b, &t, &Conditioning { word: &w, sentence: &s }, &f.idxs, true).unwrap();
    let prefilled = b.read(&[&l]).unwrap().remove(0);
    assert_close(&format!("{label} cached prefill"), &prefilled, &f.logits, 1e-4, 0.0);

    let (w, s) = (b.input(&f.word), b.input(&f.sentence));
    let l = dec.prefill(b, &t, &Conditioning { word: &w, sentence: &s }, &[], false).unwrap();
    let mut rows = vec![b.read(&[&l]).unwrap().remove(0)];
    assert_close(&format!("{label} cached empty prefix"), &rows[0], &f.logits_empty, 1e-4, 0.0);
    for &id in &f.idxs {
        let l = dec.step(b, &t, &[id]).unwrap();
        rows.push(b.read(&[&l]).unwrap().remove(0));
    }
    assert_eq!(dec.len(), k + 1);
    let mut step_err = 0f32;
    for (r, got) in rows.iter().enumerate() {
        let got = Tensor { shape: vec![got.numel()], data: got.data.clone() };
        assert_close(&format!("{label} cached step {r}"), &got, &row(&f.logits, r), 1e-4, 0.0);
        step_err = step_err.max(max_abs(&got, &row(&f.logits, r)));
    }
    let errs = [max_abs(&full, &f.logits).max(max_abs(&empty, &f.logits_empty)), max_abs(&prefilled, &f.logits), step_err];
    eprintln!("{label}: max |err| full {:.2e}, cached prefill {:.2e}, cached steps {:.2e}", errs[0], errs[1], errs[2]);
    errs
}

fn greedy(b: &mut impl Backend, f: &Fixture) -> Vec<u32> {
    let t = Transformer::load(b, &f.weights).unwrap();
    let opts = SampleOptions { greedy: true, ..Default::default() };
    generate(b, &t, &[(f.word.clone(), f.sentence.clone())], &opts).unwrap().remove(0)
}

#[test]
fn config_from_shapes() {
    let f = fixture();
    let b = &mut cpu();
    let t = Transformer::load(b, &f.weights).unwrap();
    let c = t.config;
    assert_eq!((c.embed_dim, c.clip_dim, c.num_vq, c.block_size), (128, 512, 64, 51));
    assert_eq!((c.num_layers_base, c.num_layers_head, c.num_layers_cross, c.fc_rate, c.n_head), (2, 2, 2, 4, 4));
    assert_eq!(c.word_positions, Some(77));
    // The computed table reproduces the checkpoint's `pos_embed.embed`.
    let stored = f.weights.f32("trans_base.pos_embed.embed").unwrap();
    let computed = Tensor { shape: stored.shape.clone(), data: sinusoidal_table(51, 128) };
    assert_close("sinusoidal table", &computed, &stored, 1e-5, 0.0);
}

#[test]
fn logits_cpu() {
    check_logits(&mut cpu(), &fixture(), "cpu");
}

#[test]
fn logits_gpu() {
    let f = fixture();
    let _g = lock();
    check_logits(&mut gpu_backend(WeightDType::F32), &f, "gpu f32");
}

#[test]
fn logits_gpu_f16_weights() {
    let f = fixture();
    let _g = lock();
    let run = |dtype| {
        let b = &mut gpu_backend(dtype);
        let t = Transformer::load(b, &f.weights).unwrap();
        t.forward_full(b, &f.word, &f.sentence, &f.idxs).unwrap()
    };
    let (f32s, f16s) = (run(WeightDType::F32), run(WeightDType::F16));
    let err = max_abs(&f16s, &f32s);
    let scale = f32s.data.iter().fold(0f32, |m, v| m.max(v.abs()));
    eprintln!("gpu f16 weights vs f32: max |diff| {err:.2e} (logits up to {scale:.2})");
    assert_close("f16 vs f32", &f16s, &f32s, 2e-2, 0.0);
}

#[test]
fn greedy_ids_cpu() {
    let f = fixture();
    assert_eq!(greedy(&mut cpu(), &f), f.greedy);
}

#[test]
fn greedy_ids_gpu() {
    let f = fixture();
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    let before = b.gpu.pass_cache_stats();
    assert_eq!(greedy(&mut b, &f), f.greedy);
    // Decode steps share one structure: only the prefill and the first step prepare device
    // objects, every later step reuses the first step's.
    let after = b.gpu.pass_cache_stats();
    let codes = f.greedy.len() as u64;
    assert!(codes >= 3, "fixture too short to show reuse");
    assert_eq!(after.prepared - before.prepared, 2, "passes prepared over {codes} codes ({before:?} -> {after:?})");
    assert!(after.reused - before.reused >= codes - 2, "passes reused over {codes} codes ({before:?} -> {after:?})");
}

#[test]
fn greedy_ids_gpu_coalesced_kernels() {
    // The kernel family GPUs default to (coalesced GEMV and layernorm), run here on lavapipe.
    let f = fixture();
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    b.use_kernel_family(KernelFamily::Coalesced);
    check_logits(&mut b, &f, "gpu f32 coalesced");
    assert_eq!(greedy(&mut b, &f), f.greedy);
}

/// Two texts plus a repeat of the first in one batch: each row decodes as it would alone.
fn batch_matches_single<B: Backend>(b: &mut B, f: &Fixture) {
    let t = Transformer::load(b, &f.weights).unwrap();
    let mut rng = Rng::new(5);
    let other = (
        Tensor { shape: vec![77, 512], data: f.word.data.iter().map(|v| v + rng.range(-0.5, 0.5)).collect() },
        Tensor { shape: vec![512], data: f.sentence.data.iter().map(|v| -v + rng.range(-0.5, 0.5)).collect() },
    );
    let first = (f.word.clone().reshape(&[77, 512]).unwrap(), f.sentence.clone().reshape(&[512]).unwrap());
    let conds = vec![first.clone(), other.clone(), first];
    let opts = SampleOptions { greedy: true, ..Default::default() };
    let batched = generate(b, &t, &conds, &opts).unwrap();
    for (i, c) in conds.iter().enumerate() {
        let alone = generate(b, &t, std::slice::from_ref(c), &opts).unwrap().remove(0);
        assert_eq!(batched[i], alone, "row {i}");
    }
    assert_eq!(batched[0], f.greedy);
    assert_ne!(batched[1], batched[0], "the second text should decode differently");
    // A cap shorter than END: every row stops at it.
    let capped = generate(b, &t, &conds, &SampleOptions { max_tokens: Some(5), ..opts.clone() }).unwrap();
    for (c, full) in capped.iter().zip(&batched) {
        assert_eq!(c[..], full[..full.len().min(5)]);
    }
}

#[test]
fn batched_generation_cpu() {
    batch_matches_single(&mut cpu(), &fixture());
}

#[test]
fn batched_generation_gpu() {
    let f = fixture();
    let _g = lock();
    batch_matches_single(&mut gpu_backend(WeightDType::F32), &f);
}

/// Pipelined decoding (the next step in flight while the host reads the last step's ids; the
/// default on GPUs) gives exactly the codes of the step-by-step loop: greedy (the official
/// sequence), batched with rows ending at different steps, capped, and sampled.
#[test]
fn pipelined_decode_gives_the_same_codes_gpu() {
    let f = fixture();
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    b.pipelined = true;
    assert!(b.pipelines_decode());
    let before = b.gpu.pass_cache_stats();
    assert_eq!(greedy(&mut b, &f), f.greedy);
    let after = b.gpu.pass_cache_stats();
    assert_eq!(after.prepared - before.prepared, 2, "prefill and the first step prepare, later steps reuse ({before:?} -> {after:?})");
    // END at step 3 of 50: the step already in flight is drained, and the backend stays usable.
    let te = Transformer::load(&mut b, &end_always_weights(&f)).unwrap();
    let end_opts = SampleOptions { greedy: true, min_tokens: 3, ..Default::default() };
    for pipelined in [true, false] {
        b.pipelined = pipelined;
        let mut step_done = vec![Duration::ZERO; 9];
        let ids = generate_timed(&mut b, &te, &[(f.word.clone(), f.sentence.clone())], &end_opts, 0, &mut step_done).unwrap().remove(0);
        assert_eq!(ids.len(), 3, "{ids:?}");
        // One time per step that reached the host: three codes and END.
        assert_eq!(step_done.len(), 4, "pipelined {pipelined}: {step_done:?}");
        assert!(step_done.windows(2).all(|w| w[0] <= w[1]) && step_done[0] > Duration::ZERO, "{step_done:?}");
    }
    b.pipelined = true;
    batch_matches_single(&mut b, &f);
    let t = Transformer::load(&mut b, &f.weights).unwrap();
    let conds = vec![(f.word.clone(), f.sentence.clone()); 3];
    let opts = SampleOptions { seed: 7, top_k: 5, ..Default::default() };
    // A read begun and never finished (as a generation that failed midway leaves) is dropped.
    let stray = b.state("stray", &[1]).unwrap();
    let _never_finished = b.begin_read_ids(&stray).unwrap();
    let piped = generate(&mut b, &t, &conds, &opts).unwrap();
    b.pipelined = false;
    let stepped = generate(&mut b, &t, &conds, &opts).unwrap();
    assert_eq!(piped, stepped);
}

#[test]
fn multinomial_is_seeded_per_row() {
    let f = fixture();
    let _g = lock();
    let b = &mut gpu_backend(WeightDType::F32);
    let t = Transformer::load(b, &f.weights).unwrap();
    let conds = vec![(f.word.clone(), f.sentence.clone()); 4];
    let opts = SampleOptions { seed: 42, ..Default::default() };
    let a = generate(b, &t, &conds, &opts).unwrap();
    let again = generate(b, &t, &conds, &opts).unwrap();
    assert_eq!(a, again, "same seed, same samples");
    assert!(a.iter().any(|s| s != &a[0]), "samples of one batch should differ: {a:?}");
    assert!(a.iter().all(|s| !s.is_empty() && s.iter().all(|&i| i < 64)));
    // The CPU reference draws the same ids (identical sampling arithmetic).
    let c = &mut cpu();
    let tc = Transformer::load(c, &f.weights).unwrap();
    assert_eq!(generate(c, &tc, &conds, &opts).unwrap(), a);
}

#[test]
fn bad_inputs_are_errors() {
    let f = fixture();
    let b = &mut cpu();
    let t = Transformer::load(b, &f.weights).unwrap();
    let opts = SampleOptions { greedy: true, ..Default::default() };
    let bad_shape = (Tensor::zeros(&[76, 512]), f.sentence.clone());
    let e = generate(b, &t, &[bad_shape], &opts).unwrap_err().to_string();
    assert!(e.contains("77"), "{e}");
    let mut nan = f.word.clone();
    nan.data[100] = f32::NAN;
    let e = generate(b, &t, &[(nan, f.sentence.clone())], &opts).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
    // Length options the model cannot honour are errors, not silent clamps.
    let cap = t.config.block_size - 1;
    let one = [(f.word.clone(), f.sentence.clone())];
    for (o, needle) in [
        (SampleOptions { max_tokens: Some(0), ..opts.clone() }, "at least 1".to_string()),
        (SampleOptions { max_tokens: Some(cap + 1), ..opts.clone() }, format!("{} exceeds the model's {cap}", cap + 1)),
        (SampleOptions { min_tokens: 5, max_tokens: Some(4), ..opts.clone() }, "min tokens 5".to_string()),
        (SampleOptions { min_tokens: cap + 1, ..opts.clone() }, format!("{}", cap + 1)),
    ] {
        let e = generate(b, &t, &one, &o).unwrap_err().to_string();
        assert!(e.contains(&needle), "{o:?}: {e}");
    }
    // Weights whose logits overflow to +inf: an error naming the step, on both backends, not
    // a code drawn from garbage.
    let mut overflow = f.weights.clone();
    let head = overflow.f32("trans_head.head.weight").unwrap();
    overflow.tensors.insert("trans_head.head.weight".into(), attt2m::io::weights::StoredTensor::from_f32(&head.shape, &vec![3e38; head.numel()]));
    let _g = lock();
    for (label, e) in [
        ("cpu", {
            let to = Transformer::load(b, &overflow).unwrap();
            generate(b, &to, &one, &opts).unwrap_err()
        }),
        ("gpu", {
            let g = &mut gpu_backend(WeightDType::F32);
            let to = Transformer::load(g, &overflow).unwrap();
            generate(g, &to, &one, &opts).unwrap_err()
        }),
    ] {
        let e = e.to_string();
        assert!(e.contains("sampling step 0") && e.contains("NaN or +inf"), "{label}: {e}");
    }
    drop(_g);
    let e = t.forward_full(b, &f.word, &f.sentence, &[66]).unwrap_err().to_string();
    assert!(e.contains("66"), "{e}");
    let mut missing = f.weights.clone();
    missing.tensors.remove("trans_base.cross_att.1.attn.proj.weight");
    let e = Transformer::load(b, &missing).err().unwrap().to_string();
    assert!(e.contains("trans_base.cross_att.1.attn.proj.weight"), "{e}");
    // A head count whose head dim the attention kernels cannot take is refused at load, by
    // name, on both backends (it used to panic in the GPU launcher).
    let mut heads = f.weights.clone();
    heads.metadata.insert("n_head".into(), "64".into());
    let e = Transformer::load(b, &heads).err().unwrap().to_string();
    assert!(e.contains("n_head 64") && e.contains("head dim 2"), "{e}");
    let e = Transformer::load(&mut gpu_backend(WeightDType::F32), &heads).err().unwrap().to_string();
    assert!(e.contains("multiple of 4"), "{e}");
}

/// Full released size (embed 1024, 9+9 blocks, 2 cross, 513 classes, 16 heads) with random
/// weights: a batch of 3 through the cached decoder (single-row GEMV steps) matches full
/// recompute (9 rows, the tiled matmul path) on the GPU for a few steps, and both match the
/// CPU backend's full forward (the scalar reference).
#[test]
fn full_size_cached_matches_full_gpu() {
    let t0 = std::time::Instant::now();
    let listing = std::fs::read_to_string(Path::new(DIR).join("state_dict_keys.txt")).unwrap();
    let store = synthetic_transformer(&transformer_shapes(&listing).unwrap(), 16, 7);
    let mut rng = Rng::new(3);
    let batch = 3;
    let (word, sentence) = (rng.tensor(&[batch, 77, 512], 1.0), rng.tensor(&[batch, 512], 1.0));
    let ids: Vec<u32> = vec![3, 500, 0, 511, 512, 250];
    let k = ids.len() / batch;
    let _g = lock();
    let b = &mut gpu_backend(WeightDType::F32);
    let t = Transformer::load(b, &store).unwrap();
    let t_load = t0.elapsed();
    let c = t.config;
    assert_eq!((c.embed_dim, c.num_layers_base, c.num_layers_head, c.num_layers_cross, c.classes(), c.n_head), (1024, 9, 9, 2, 513, 16));
    let full = t.forward_full(b, &word, &sentence, &ids).unwrap();
    let t_full = t0.elapsed();
    let mut dec = t.decoder(b, batch, 77).unwrap();
    let (w, s) = (b.input(&word), b.input(&sentence));
    let l = dec.prefill(b, &t, &Conditioning { word: &w, sentence: &s }, &[], false).unwrap();
    let mut rows = vec![b.read(&[&l]).unwrap().remove(0)];
    for step in 0..k {
        let step_ids: Vec<u32> = (0..batch).map(|r| ids[r * k + step]).collect();
        let l = dec.step(b, &t, &step_ids).unwrap();
        rows.push(b.read(&[&l]).unwrap().remove(0));
    }
    // rows[p] is [batch, 1, classes]; full is [batch, k + 1, classes].
    let v = c.classes();
    let mut got = Tensor::zeros(&full.shape);
    for (p, r) in rows.iter().enumerate() {
        for bi in 0..batch {
            got.data[(bi * (k + 1) + p) * v..][..v].copy_from_slice(&r.data[bi * v..(bi + 1) * v]);
        }
    }
    let spread = full.data.iter().fold(0f32, |m, x| m.max(x.abs()));
    eprintln!(
        "full size: cached vs full max |diff| {:.2e} (|logits| up to {spread:.2}); load {:.1?}, full {:.1?}, cached {:.1?}",
        max_abs(&got, &full), t_load, t_full - t_load, t0.elapsed() - t_full
    );
    assert!(spread > 0.1, "degenerate logits");
    assert_close("full size cached vs full", &got, &full, 1e-3, 1e-4);
    // And against the scalar reference: the same weights' full forward on the CPU backend.
    let c = &mut cpu();
    let tc = Transformer::load(c, &store).unwrap();
    drop(store);
    let reference = tc.forward_full(c, &word, &sentence, &ids).unwrap();
    eprintln!("full size: GPU cached vs CPU max |diff| {:.2e}, GPU full vs CPU {:.2e}", max_abs(&got, &reference), max_abs(&full, &reference));
    assert_close("full size GPU cached vs CPU", &got, &reference, 1e-3, 1e-4);
    assert_close("full size GPU full vs CPU", &full, &reference, 1e-3, 1e-4);
}

/// A head that always prefers END: END is masked until `min_tokens` codes exist, then stops.
/// The fixture's weights with a head that makes END the certain choice at every step (a
/// constant final layernorm output aligned with END's head row).
fn end_always_weights(f: &Fixture) -> WeightStore {
    let mut w = f.weights.clone();
    let c = 128;
    let v: Vec<f32> = (0..c).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
    w.tensors.insert("trans_head.ln_f.weight".into(), attt2m::io::weights::StoredTensor::from_f32(&[c], &vec![0.0; c]));
    w.tensors.insert("trans_head.ln_f.bias".into(), attt2m::io::weights::StoredTensor::from_f32(&[c], &v));
    let mut head = w.f32("trans_head.head.weight").unwrap();
    for (i, x) in head.data[64 * c..65 * c].iter_mut().enumerate() {
        *x = 10.0 * v[i];
    }
    w.tensors.insert("trans_head.head.weight".into(), attt2m::io::weights::StoredTensor::from_f32(&[65, c], &head.data));
    w
}

#[test]
fn min_tokens_masks_end() {
    let f = fixture();
    let w = end_always_weights(&f);
    let b = &mut cpu();
    let t = Transformer::load(b, &w).unwrap();
    let conds = [(f.word.clone(), f.sentence.clone())];
    for min in [0, 1, 3] {
        let opts = SampleOptions { greedy: true, min_tokens: min, ..Default::default() };
        let ids = generate(b, &t, &conds, &opts).unwrap().remove(0);
        assert_eq!(ids.len(), min, "min_tokens {min}: {ids:?}");
        let opts = SampleOptions { seed: 1, min_tokens: min, ..Default::default() };
        assert_eq!(generate(b, &t, &conds, &opts).unwrap()[0].len(), min);
    }
}

/// The released model's head shape (`trans_hd64`: 4 heads of 64, f16 file): the official greedy
/// ids, which run the decode-attention, KV-cache and split-store kernels.
struct Hd64 {
    weights: WeightStore,
    word: Tensor,
    sentence: Tensor,
    ids: Vec<u32>,
}

fn hd64() -> Hd64 {
    let p = |n: &str| Path::new(DIR).join(format!("trans_hd64.{n}"));
    let ids: Vec<u32> = serde_json::from_str(&std::fs::read_to_string(p("ids.json")).unwrap()).unwrap();
    Hd64 {
        weights: WeightStore::open(&p("weights.safetensors")).unwrap(),
        word: attt2m::io::npy::read_npy_f32(p("word.npy")).unwrap().reshape(&[77, 512]).unwrap(),
        sentence: attt2m::io::npy::read_npy_f32(p("sent.npy")).unwrap().reshape(&[512]).unwrap(),
        ids,
    }
}

fn hd64_greedy(b: &mut impl Backend, f: &Hd64) -> Vec<u32> {
    let t = Transformer::load(b, &f.weights).unwrap();
    assert_eq!(t.config.embed_dim / t.config.n_head, 64, "the fixture's head dim");
    let opts = SampleOptions { greedy: true, ..Default::default() };
    generate(b, &t, &[(f.word.clone(), f.sentence.clone())], &opts).unwrap().remove(0)
}

#[test]
fn hd64_greedy_ids_cpu() {
    let f = hd64();
    assert_eq!(f.ids.len(), 50);
    assert_eq!(hd64_greedy(&mut cpu(), &f), f.ids);
}

/// Every kernel family and load variant the adapter runs (portable, coalesced, subgroup; 64-bit,
/// wide, interleaved, texture weights and KV caches), f32 and f16 device storage, the default
/// choices (the adapter profile's), and pipelined decoding: the official ids exactly.
#[test]
fn hd64_greedy_ids_every_kernel_family() {
    let f = hd64();
    let _g = lock();
    let mut runs = 0;
    for dtype in [WeightDType::F32, WeightDType::F16] {
        // Each family with its plainest loads and, in the subgroup family, its widest (wide,
        // interleaved, texture where the adapter has them): what lies between is covered by the
        // ops tests, and each run here is 50 decode steps.
        let widest = |l: &str| l.contains(&format!("texture={}", gpu().textures));
        let keep = |l: &str| (!l.contains("wide=true") || widest(l)) && (dtype == WeightDType::F32 || l.contains(&format!("int64={}", gpu().int64)));
        for (label, mut b) in gpu_variants(dtype, true, true).into_iter().filter(|(l, _)| keep(l)) {
            assert_eq!(hd64_greedy(&mut b, &f), f.ids, "{label} {dtype:?}");
            runs += 1;
        }
        let mut b = attt2m::backend::GpuBackend::tuned(gpu(), dtype).unwrap();
        b.pipelined = true;
        assert_eq!(hd64_greedy(&mut b, &f), f.ids, "the default choices, pipelined, {dtype:?}");
    }
    eprintln!("hd64: official ids on {runs} kernel variants and the defaults ({} lanes)", gpu().lanes);
    assert!(runs >= 4);
}
