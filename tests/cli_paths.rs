//! An output path that is an input file (however spelled), or that two outputs of one run share,
//! is refused before any work: a non-zero exit, a message naming both flags, the input unchanged
//! and nothing written.

use std::path::{Path, PathBuf};
use std::process::Command;

const FIX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env_remove("ATTT2M_WEIGHTS");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-paths-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Copies fixture `rel` into `dir` as `name` (the test may not touch the fixtures themselves).
fn copy(dir: &Path, rel: &str, name: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::copy(Path::new(FIX).join(rel), &p).unwrap();
    p
}

/// Runs `args` in `dir`; asserts a failure whose message has every `needles`, that `keep` is
/// byte-for-byte unchanged, and that `dir` holds exactly the files it held before.
fn refused(dir: &Path, args: &[&str], needles: &[&str], keep: &Path) {
    let before = std::fs::read(keep).unwrap();
    let listing = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    let files = listing(dir);
    let o = bin().args(args).current_dir(dir).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
    }
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(std::fs::read(keep).unwrap(), before, "{args:?} changed {}", keep.display());
    assert_eq!(listing(dir), files, "{args:?} left files behind");
}

#[test]
fn outputs_never_overwrite_inputs_or_each_other() {
    let d = tmp("all");
    let clip = copy(&d, "official/clip_text.weights.safetensors", "c.safetensors");
    let vq = copy(&d, "official/vqvae_t2m.weights.safetensors", "vq.safetensors");
    let pth = copy(&d, "official/vqvae_t2m.pth", "vq.pth");
    let feats = copy(&d, "humanml3d/012314_features.npy", "f.npy");
    let mean = copy(&d, "humanml3d/Mean.npy", "mean.npy");
    refused(&d, &["embed-text", "--clip", "c.safetensors", "--out", "c.safetensors", "a person walks"], &["--out", "--clip", "destroy"], &clip);
    // The same file under another spelling.
    refused(&d, &["embed-text", "--clip", "c.safetensors", "--out", "./../cli-paths-all/c.safetensors", "hi"], &["--out", "--clip"], &clip);
    refused(&d, &["encode", "--vqvae", "vq.safetensors", "--motion", "f.npy", "--out", "f.npy"], &["--out", "--motion"], &feats);
    refused(&d, &["encode", "--vqvae", "vq.safetensors", "--motion", "f.npy", "--out", "vq.safetensors"], &["--out", "--vqvae"], &vq);
    refused(&d, &["reconstruct", "--vqvae", "vq.safetensors", "--motion", "f.npy", "--mean", "mean.npy", "--std", "mean.npy", "--out", "mean.npy"], &["--out", "--mean"], &mean);
    refused(&d, &["joints", "--features", "f.npy", "--out", "f.npy"], &["--out", "--features"], &feats);
    refused(&d, &["convert", "--vqvae", "vq.pth", "--out", "vq.pth"], &["--out", "--vqvae"], &pth);
    // Two outputs of one run on the same path, and side outputs with the wrong extension.
    refused(&d, &["joints", "--features", "f.npy", "--out", "a.bvh", "--out", "./a.bvh"], &["--out", "same file"], &feats);
    refused(&d, &["generate", "--weights", "c.safetensors", "--text", "x", "--out", "a.npy", "--features-out", "a.npy"], &["--out", "--features-out", "same file"], &clip);
    refused(&d, &["generate", "--weights", "c.safetensors", "--text", "x", "--out", "a.json", "--codes-out", "a.json"], &["--codes-out", "same file"], &clip);
    refused(&d, &["generate", "--weights", "c.safetensors", "--text", "x", "--out", "a.gif", "--attention-png", "a.gif"], &["--attention-png"], &clip);
    refused(&d, &["generate", "--weights", "c.safetensors", "--text", "x", "--out", "a.bvh", "--codes-out", "c.npy"], &["--codes-out", ".json"], &clip);
    // A bundle that happens to have an output's extension: its name alone must not decide.
    let odd = copy(&d, "official/clip_text.weights.safetensors", "bundle.npy");
    refused(&d, &["generate", "--weights", "bundle.npy", "--text", "x", "--out", "bundle.npy"], &["--out", "--weights", "destroy"], &odd);
}
