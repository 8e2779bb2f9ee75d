//! `attt2m generate` end to end on a small synthetic bundle (lavapipe in CI): every output format,
//! byte-identical reruns for a seed, the attention map, and clear failures on bad input. Also the
//! library API on both backends.

use attt2m::backend::{CpuBackend, GpuBackend};
use attt2m::engine::{Engine, GenerateOptions};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::io::tokenizer::ClipTokenizer;
use attt2m::io::weights::WeightStore;
use attt2m::model::sampler::SampleOptions;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, OnceLock};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env_remove("ATTT2M_WEIGHTS");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-generate-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small synthetic bundle, written once per test binary.
fn bundle() -> &'static Path {
    static B: OnceLock<PathBuf> = OnceLock::new();
    B.get_or_init(|| {
        let p = tmp("bundle").join("small.safetensors");
        let o = bin().args(["synth", "--dataset", "t2m", "--seed", "5", "--small", "--out"]).arg(&p).output().unwrap();
        assert!(o.status.success(), "synth failed: {}", String::from_utf8_lossy(&o.stderr));
        p
    })
}

fn generate(dir: &Path, extra: &[&str]) -> std::process::Output {
    bin()
        .args(["generate", "--quiet", "--weights"])
        .arg(bundle())
        .args(["--text", "a person walks in a circle", "--seed", "11", "--max-tokens", "6"])
        .args(["--out", "m.bvh", "--out", "m.npy", "--out", "m.json", "--out", "m.gif", "--features-out", "f.npy", "--attention-png", "att.png", "--codes-out", "codes.json"])
        .args(extra)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn writes_every_format_and_reruns_byte_identically() {
    let (a, b) = (tmp("a"), tmp("b"));
    for d in [&a, &b] {
        let o = generate(d, &[]);
        assert!(o.status.success(), "generate failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    for f in ["m.bvh", "m.npy", "m.json", "m.gif", "f.npy", "att.png", "codes.json"] {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(!x.is_empty(), "{f} is empty");
        assert_eq!(x, y, "{f} differs between two runs with the same seed");
    }
    let codes: Vec<u32> = serde_json::from_slice(&std::fs::read(a.join("codes.json")).unwrap()).unwrap();
    assert!(!codes.is_empty() && codes.len() <= 6);
    let joints = attt2m::io::npy::read_npy_f32(a.join("m.npy")).unwrap();
    assert_eq!(joints.shape, vec![4 * codes.len(), 22, 3]);
    let feats = attt2m::io::npy::read_npy_f32(a.join("f.npy")).unwrap();
    assert_eq!(feats.shape, vec![4 * codes.len(), 263]);
    let bvh = attt2m::io::motion::bvh::parse_bvh(&std::fs::read_to_string(a.join("m.bvh")).unwrap()).unwrap();
    assert_eq!(bvh.num_joints(), 22);
    // The PNG decodes and is not blank.
    let dec = png::Decoder::new(std::io::Cursor::new(std::fs::read(a.join("att.png")).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    r.next_frame(&mut buf).unwrap();
    assert!(buf.iter().any(|&v| v < 200), "attention map is blank");
}

#[test]
fn samples_and_prompts_are_numbered() {
    let d = tmp("many");
    std::fs::write(d.join("prompts.txt"), "a person jumps\n\na person sits down\n").unwrap();
    let o = bin()
        .args(["generate", "--quiet", "--weights"])
        .arg(bundle())
        .args(["--prompts", "prompts.txt", "--samples", "2", "--max-tokens", "3", "--out", "m.npy"])
        .current_dir(&d)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for p in 0..2 {
        for s in 0..2 {
            assert!(d.join(format!("m-p{p}-s{s}.npy")).exists(), "missing m-p{p}-s{s}.npy");
        }
    }
}

/// A request run in batches of 2 (and of 1) gives the files of the same request in one batch:
/// each motion draws from (seed, its request row), whichever batch runs it.
#[test]
fn batch_size_does_not_change_the_files() {
    let run = |name: &str, extra: &[&str]| -> Vec<(String, Vec<u8>)> {
        let d = tmp(name);
        let o = bin()
            .args(["generate", "--weights"])
            .arg(bundle())
            .args(["--text", "a person walks", "--text", "a man jumps", "--samples", "3", "--seed", "9", "--out", "m.npy", "--codes-out", "c.json"])
            .args(extra)
            .current_dir(&d)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        let mut files: Vec<(String, Vec<u8>)> =
            std::fs::read_dir(&d).unwrap().map(|e| e.unwrap()).map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())).collect();
        files.sort();
        files.push(("stderr".into(), err.lines().find(|l| l.contains("batch(es)")).unwrap_or_default().split(" on ").next().unwrap_or_default().as_bytes().to_vec()));
        files
    };
    let mut one = run("batch-all", &[]);
    let mut two = run("batch-2", &["--batch-size", "2"]);
    let mut single = run("batch-1", &["--batch-size", "1"]);
    assert_eq!(String::from_utf8_lossy(&one.pop().unwrap().1), "6 motion(s) in 1 batch(es)");
    assert_eq!(String::from_utf8_lossy(&two.pop().unwrap().1), "6 motion(s) in 3 batch(es)");
    assert_eq!(String::from_utf8_lossy(&single.pop().unwrap().1), "6 motion(s) in 6 batch(es)");
    assert_eq!(one.len(), 7);
    assert!(one == two && one == single, "batched runs differ");
}

fn fails(args: &[&str], dir: &Path, needle: &str) {
    let o = bin().args(args).current_dir(dir).output().unwrap();
    assert!(!o.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(needle), "{args:?}: stderr lacks `{needle}`:\n{err}");
}

#[test]
fn bad_input_is_a_clear_error_and_writes_nothing() {
    let d = tmp("bad");
    let w = bundle().to_str().unwrap();
    fails(&["generate", "--text", "walk", "--out", "x.bvh"], &d, "attt2m convert");
    fails(&["generate", "--weights", "nope.safetensors", "--text", "walk", "--out", "x.bvh"], &d, "no such file");
    fails(&["generate", "--weights", w, "--text", "walk", "--out", "x.fbx"], &d, "unknown output format");
    fails(&["generate", "--weights", w, "--text", "walk", "--out", "no/such/dir/x.bvh"], &d, "cannot write here");
    std::fs::write(d.join("empty.txt"), "\n\n").unwrap();
    fails(&["generate", "--weights", w, "--prompts", "empty.txt", "--out", "x.bvh"], &d, "no prompts");
    // A bundle without feature statistics.
    let store = WeightStore::open(bundle()).unwrap();
    let mut t = store.tensors.clone();
    t.remove("mean");
    t.remove("std");
    let nostats = d.join("nostats.safetensors");
    attt2m::io::weights::write_safetensors(&nostats, &t, &store.metadata).unwrap();
    fails(&["generate", "--weights", nostats.to_str().unwrap(), "--text", "walk", "--out", "x.bvh"], &d, "mean");
    let left: Vec<_> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert!(left.iter().all(|f| !f.starts_with('x') && !f.contains(".tmp")), "outputs left behind: {left:?}");
}

/// A kernel's defines split into its base variant's and its epilogue's, each sorted.
fn split_epilogue(d: &[&'static str]) -> (Vec<&'static str>, Vec<&'static str>) {
    let (mut ep, mut base): (Vec<&'static str>, Vec<&'static str>) = d.iter().partition(|x| attt2m::ops::EPILOGUE_DEFINES.contains(x));
    base.sort();
    ep.sort();
    (base, ep)
}

#[test]
fn library_api_gives_the_same_greedy_codes_on_gpu_and_reference() {
    let store = WeightStore::open(bundle()).unwrap();
    let opts = GenerateOptions { sampling: SampleOptions { greedy: true, max_tokens: Some(8), ..Default::default() }, samples: 1, ..Default::default() };
    let texts = ["a person walks forward", "a person turns around"];
    let mut cpu = Engine::load(CpuBackend::new(), &store, ClipTokenizer::embedded().unwrap()).unwrap();
    let want = cpu.generate(&texts, &opts).unwrap();
    let gpu = Arc::new(Gpu::new(None).unwrap());
    let mut e = Engine::load(GpuBackend::new(gpu, WeightDType::F32), &store, ClipTokenizer::embedded().unwrap()).unwrap();
    let got = e.generate(&texts, &opts).unwrap();
    for (g, w) in got.motions.iter().zip(&want.motions) {
        assert_eq!(g.codes, w.codes, "prompt {}", g.prompt);
        let err = g.motion.joints.data.iter().zip(&w.motion.joints.data).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(err < 1e-3, "joints differ by {err}");
    }
    // Every kernel variant the engine compiled is one that tests/shaders.rs validates with naga:
    // its base variant is listed, and so is its epilogue on its shader.
    let (mut bases, mut epis) = (std::collections::HashSet::new(), std::collections::HashSet::new());
    for k in attt2m::ops::all_kernels() {
        let (b, ep) = split_epilogue(k.defines);
        bases.insert((k.shader, k.entry, b));
        epis.insert((k.shader, ep));
    }
    let compiled = e.backend.gpu.compiled_kernels();
    assert!(compiled.len() > 10, "a generation compiles its kernels: {compiled:?}");
    for k in compiled {
        let (b, ep) = split_epilogue(k.defines);
        assert!(bases.contains(&(k.shader, k.entry, b)), "{k:?}: its base variant is not in ops::all_kernels");
        assert!(epis.contains(&(k.shader, ep)), "{k:?}: its epilogue is not in ops::all_kernels");
    }
    let (maps, tokens) = e.attention_maps(&got.motions[0]).unwrap();
    assert_eq!(maps.len(), 2);
    assert_eq!(tokens[0], "<sot>");
    let k = got.motions[0].codes.len();
    for m in &maps {
        assert_eq!(m.shape, vec![k, 77]);
        for i in 0..k {
            // Code i attends to word positions 0..=i only; each row sums to 1.
            let row = &m.data[i * 77..(i + 1) * 77];
            assert!(row[i + 1..].iter().all(|&v| v == 0.0));
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        }
    }
}

#[test]
fn full_size_synthetic_bundle_generates_every_format_reproducibly() {
    // The released shapes (CLIP 63 M, transformer 254 M, VQ 20 M parameters), f16: what a user's
    // converted bundle looks like. Few codes keep it to seconds on lavapipe.
    let d = tmp("full");
    let big = d.join("full.safetensors");
    let o = bin().args(["synth", "--dataset", "t2m", "--seed", "2", "--dtype", "f16", "--out"]).arg(&big).output().unwrap();
    assert!(o.status.success(), "synth failed: {}", String::from_utf8_lossy(&o.stderr));
    let run = |sub: &str| {
        let dir = d.join(sub);
        std::fs::create_dir_all(&dir).unwrap();
        let o = bin()
            .args(["generate", "--quiet", "--f16", "--weights"])
            .arg(&big)
            .args(["--text", "a person walks in a circle clockwise", "--seed", "4", "--min-tokens", "2", "--max-tokens", "2"])
            .args(["--out", "m.bvh", "--out", "m.npy", "--out", "m.json", "--out", "m.gif", "--features-out", "f.npy"])
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "generate failed: {}", String::from_utf8_lossy(&o.stderr));
        dir
    };
    let (a, b) = (run("a"), run("b"));
    for f in ["m.bvh", "m.npy", "m.json", "m.gif", "f.npy"] {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(!x.is_empty());
        assert_eq!(x, y, "{f} differs between two runs with the same seed");
    }
    let joints = attt2m::io::npy::read_npy_f32(a.join("m.npy")).unwrap();
    assert_eq!(joints.shape, vec![8, 22, 3]);
    let _ = std::fs::remove_dir_all(&d);
}

/// An f16 bundle is kept in f16 on the device by default (widening it doubles the memory for
/// the same values); an f32 bundle stays f32 unless `f16` is asked.
#[test]
fn an_f16_bundle_opens_in_f16_by_default() {
    let f16 = tmp("f16-bundle").join("small.safetensors");
    let o = bin().args(["synth", "--small", "--seed", "3", "--dtype", "f16", "--out"]).arg(&f16).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let default = attt2m::engine::EngineOptions::default();
    let e = Engine::open(&f16, &default).unwrap();
    assert_eq!(e.backend.dtype, WeightDType::F16);
    let e = Engine::open(bundle(), &default).unwrap();
    assert_eq!(e.backend.dtype, WeightDType::F32);
    let e = Engine::open(bundle(), &attt2m::engine::EngineOptions { dtype: attt2m::engine::Dtype::F16, ..Default::default() }).unwrap();
    assert_eq!(e.backend.dtype, WeightDType::F16);
    // An f16 bundle widened on request, and the model says how it is stored.
    let e = Engine::open(&f16, &attt2m::engine::EngineOptions { dtype: attt2m::engine::Dtype::F32, ..Default::default() }).unwrap();
    assert_eq!((e.backend.dtype, e.model().info().dtype), (WeightDType::F32, WeightDType::F32));
    assert_eq!(Engine::open(&f16, &default).unwrap().model().info().dtype, WeightDType::F16);
    // --dtype on the command line: a bad value, and --f16 beside it, are usage errors; nothing written.
    let dir = tmp("dtype-flags");
    let out = dir.join("m.bvh");
    for (args, words) in [(vec!["--dtype", "bf16"], "invalid value 'bf16'"), (vec!["--dtype", "f32", "--f16"], "cannot be used with")] {
        let o = bin().args(["generate", "--weights"]).arg(&f16).args(["--text", "a person walks", "--out"]).arg(&out).args(&args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(words), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(!out.exists());
    }
    let o = bin().args(["generate", "--quiet", "--weights"]).arg(&f16).args(["--text", "a person walks", "--max-tokens", "2", "--dtype", "f32", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success() && out.exists(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `Hooks::end_rows` (a server's client gone): an ended row is left out and stops holding the
/// batch; the others get what they would without it; every row ended is `Cancelled`.
#[test]
fn ended_rows_leave_the_others_unchanged() {
    use attt2m::engine::{Hooks, PromptOptions};
    let mut e = Engine::open(bundle(), &attt2m::engine::EngineOptions::default()).unwrap();
    let texts = ["a person walks", "a person jumps high", "someone waves"];
    let per_prompt = (0..3).map(|i| PromptOptions { seed: Some(i), max_tokens: Some(12), ..Default::default() }).collect();
    let opts = GenerateOptions { per_prompt, batch_size: Some(3), ..Default::default() };
    let all = e.generate(&texts, &opts).unwrap();
    let mut hooks = Hooks { end_rows: Some(Box::new(|row| row == 1)), ..Hooks::default() };
    let some = e.generate_with(&texts, &opts, &mut hooks).unwrap();
    assert_eq!(some.motions.iter().map(|g| g.prompt).collect::<Vec<_>>(), [0, 2]);
    for g in &some.motions {
        let want = &all.motions[g.prompt];
        assert_eq!((&g.codes, &g.motion.joints.data), (&want.codes, &want.motion.joints.data), "prompt {}", g.prompt);
    }
    let mut hooks = Hooks { end_rows: Some(Box::new(|_| true)), ..Hooks::default() };
    assert!(matches!(e.generate_with(&texts, &opts, &mut hooks), Err(attt2m::Error::Cancelled)));
    // And the context is as good as before.
    assert_eq!(e.generate(&texts, &opts).unwrap().motions[1].codes, all.motions[1].codes);
}

#[test]
fn an_exact_length_is_seconds_or_codes_and_not_min_or_max() {
    let d = tmp("exact-length");
    let o = bin().args(["generate", "--quiet", "--weights"]).arg(bundle()).args(["--text", "a person walks", "--codes", "7", "--out", "m.npy", "--codes-out", "c.json"]).current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let codes: Vec<u32> = serde_json::from_slice(&std::fs::read(d.join("c.json")).unwrap()).unwrap();
    assert_eq!(codes.len(), 7);
    for extra in [&["--seconds", "2", "--max-tokens", "3"][..], &["--seconds", "2", "--codes", "3"], &["--codes", "2", "--min-tokens", "3"]] {
        let o = bin().args(["generate", "--quiet", "--weights"]).arg(bundle()).args(["--text", "a", "--out", "m.npy"]).args(extra).current_dir(&d).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let o = bin().args(["generate", "--quiet", "--weights"]).arg(bundle()).args(["--text", "a", "--out", "m2.npy", "--seconds", "99"]).current_dir(&d).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--seconds") && err.contains("1 to 50"), "{err}");
    assert!(!d.join("m2.npy").exists());
}
