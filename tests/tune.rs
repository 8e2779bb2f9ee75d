//! `attt2m tune` and its cache: a real tuning run on this adapter writes an entry keyed by it; a
//! matching entry decides the engine's kernels (and gives the same codes), a stale or foreign one
//! is ignored, a corrupt file is an error naming it.

use attt2m::diag::tune::{self, TuneCache, TuneEntry, TuneKey};
use attt2m::engine::{Engine, EngineOptions, GenerateOptions};
use attt2m::gpu::choice::Why;
use attt2m::gpu::{Gpu, KernelFamily, OpClass, Variant};
use attt2m::model::sampler::SampleOptions;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env_remove("ATTT2M_TUNE_CACHE");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("tune-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Codes and kernels of an engine opened as the command line opens it (the variables applied),
/// or with the library's defaults (`env` false: nothing read).
fn greedy_codes_with(bundle: &Path, env: bool) -> (Vec<Vec<u32>>, [Variant; 4]) {
    let runtime = env.then(|| attt2m::gpu::RuntimeOptions::from_env().unwrap());
    let mut e = Engine::open(bundle, &EngineOptions { runtime, ..Default::default() }).unwrap();
    let opts = GenerateOptions { sampling: SampleOptions { greedy: true, max_tokens: Some(6), ..Default::default() }, samples: 1, ..Default::default() };
    let out = e.generate(&["a person jumps", "a person sits down"], &opts).unwrap();
    (out.motions.iter().map(|m| m.codes.clone()).collect(), e.backend.choices())
}

fn greedy_codes(bundle: &Path) -> (Vec<Vec<u32>>, [Variant; 4]) {
    greedy_codes_with(bundle, true)
}

#[test]
fn tune_cache_decides_the_kernels_and_is_keyed_by_adapter_and_build() {
    let dir = tmp("cache");
    let path = dir.join("nested").join("tune.json");
    // A real run on this adapter (one repetition per measurement).
    let o = bin().args(["tune", "--reps", "1", "--cache"]).arg(&path).output().unwrap();
    assert!(o.status.success(), "tune failed: {}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("after:") && stdout.contains("measured by `attt2m tune`"), "{stdout}");
    let gpu = Gpu::new(None).unwrap();
    let key = TuneKey::of(&gpu);
    assert_eq!(key, TuneKey::of(&gpu), "the key is stable");
    let cache = TuneCache::load(&path).unwrap();
    let entry = cache.find(&key).expect("an entry for this adapter and build");
    assert_eq!(entry.choices.len(), OpClass::ALL.len());
    assert!(entry.measurements.iter().all(|m| m.ms > 0.0), "every candidate was timed");
    // Every class's winner passed its reference check at every shape.
    for (class, v) in &entry.choices {
        assert!(entry.measurements.iter().filter(|m| m.class == *class && m.variant == *v).all(|m| m.pass), "{class:?} winner {v:?} failed a check");
    }

    // An entry of our own: linear layers and attention on the portable kernels.
    let forced = TuneEntry {
        key: key.clone(),
        choices: vec![(OpClass::Linear, Variant::PORTABLE), (OpClass::Attention, Variant::PORTABLE)],
        measurements: vec![],
    };
    let mut c = TuneCache::default();
    c.put(forced.clone());
    c.save(&path).unwrap();
    let ch = tune::choices_for(&gpu, Some(&path)).unwrap();
    assert!(matches!(ch.why, Why::Tuned(_)), "{:?}", ch.why);
    assert_eq!(ch.of(OpClass::Linear), Variant::PORTABLE);
    assert_eq!(ch.of(OpClass::Conv), attt2m::gpu::Choices::for_gpu(&gpu).of(OpClass::Conv), "classes it does not name keep the profile's");

    // The engine follows it, and its codes do not change with the kernels.
    let bundle = dir.join("small.safetensors");
    let o = bin().args(["synth", "--dataset", "t2m", "--seed", "9", "--small", "--out"]).arg(&bundle).output().unwrap();
    assert!(o.status.success(), "synth failed: {}", String::from_utf8_lossy(&o.stderr));
    std::env::set_var("ATTT2M_TUNE_CACHE", &path);
    let (tuned_codes, tuned) = greedy_codes(&bundle);
    assert_eq!(tuned[OpClass::Linear as usize].family, KernelFamily::Portable);
    assert_eq!(tuned[OpClass::Attention as usize].family, KernelFamily::Portable);
    let profile = attt2m::gpu::Choices::for_gpu(&gpu);
    // The library's defaults read no variable: not the cache the environment names, and a
    // junk value there (which the command line refuses) changes nothing.
    std::env::set_var("ATTT2M_CHECKED", "maybe");
    std::env::set_var("ATTT2M_SHADER_DIR", dir.join("no-such-shaders"));
    let (hermetic_codes, hermetic) = greedy_codes_with(&bundle, false);
    assert!(attt2m::gpu::RuntimeOptions::from_env().is_err(), "the command line's reading refuses ATTT2M_CHECKED=maybe");
    std::env::remove_var("ATTT2M_CHECKED");
    std::env::remove_var("ATTT2M_SHADER_DIR");
    assert_eq!(hermetic, OpClass::ALL.map(|c| profile.of(c).clamp(&gpu)), "EngineOptions::default(): the profile, no tune cache");
    std::env::set_var("ATTT2M_TUNE", "0");
    let (default_codes, default) = greedy_codes(&bundle);
    std::env::remove_var("ATTT2M_TUNE");
    assert_eq!(hermetic_codes, default_codes);
    assert_eq!(default, OpClass::ALL.map(|c| profile.of(c).clamp(&gpu)), "ATTT2M_TUNE=0: the profile");
    assert_eq!(tuned_codes, default_codes, "greedy codes with the tuned and the default kernels");

    // A stale entry (other kernels, or another adapter) is ignored.
    let mut stale = forced.clone();
    stale.key.kernels_hash = "0".repeat(64);
    let mut other = forced;
    other.key.name.push_str(" (another GPU)");
    let mut c = TuneCache::default();
    c.put(stale);
    c.put(other);
    c.save(&path).unwrap();
    let ch = tune::choices_for(&gpu, Some(&path)).unwrap();
    assert!(matches!(ch.why, Why::Profile(_)), "a stale entry must not apply: {:?}", ch.why);

    // A corrupt cache blocks nothing: the engine and selftest warn and run the profile's
    // kernels; `tune` replaces it with a good one (a repair), warning.
    std::fs::write(&path, b"{ not json").unwrap();
    let ch = tune::choices_for(&gpu, Some(&path)).unwrap();
    assert!(matches!(ch.why, Why::Profile(_)), "a corrupt cache is ignored: {:?}", ch.why);
    let o = bin().args(["selftest", "--quick"]).env("ATTT2M_TUNE_CACHE", &path).output().unwrap();
    assert!(o.status.success(), "selftest with a corrupt cache: {}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("ignoring the tune cache"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin().args(["tune", "--reps", "1", "--cache"]).arg(&path).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("tune.json") && err.contains("replaced"), "{err}");
    assert!(TuneCache::load(&path).unwrap().find(&key).is_some(), "the repaired cache holds this adapter's entry");
    // Not a regular file (a FIFO would block a reader): refused by the reader, before any read.
    let fifo = dir.join("fifo.json");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let err = TuneCache::load(&fifo).unwrap_err().to_string();
    assert!(err.contains("fifo.json") && err.contains("not a regular file"), "{err}");
    // Two updates at once keep both entries (read-modify-write under a lock).
    let shared = dir.join("shared.json");
    let threads: Vec<_> = (0..8)
        .map(|i| {
            let (shared, mut e) = (shared.clone(), entry.clone());
            e.key.name = format!("adapter {i}");
            std::thread::spawn(move || TuneCache::update(&shared, |c| c.put(e)).unwrap())
        })
        .collect();
    threads.into_iter().for_each(|t| t.join().unwrap());
    assert_eq!(TuneCache::load(&shared).unwrap().entries.len(), 8, "no entry lost");
    std::env::remove_var("ATTT2M_TUNE_CACHE");
}
