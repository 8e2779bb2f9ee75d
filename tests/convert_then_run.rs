//! The official `.pth` checkpoints, converted by `attt2m convert`, drive stage 1 and stage 2 to
//! the official goldens through the CLI (GPU): encode gives the fixture's codes, sample gives its
//! greedy ids.

use attt2m::io::npy::write_npy_f32;
use attt2m::io::weights::WeightStore;
use attt2m::Tensor;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/official").join(name)
}

fn attt2m(args: &[&str], dir: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_attt2m")).args(args).current_dir(dir).output().unwrap();
    assert!(o.status.success(), "attt2m {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
}

fn squeeze(t: Tensor) -> Tensor {
    let shape: Vec<usize> = t.shape[1..].to_vec();
    t.reshape(&shape).unwrap()
}

#[test]
fn converted_checkpoints_reproduce_the_goldens() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("convert-run");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();

    // Stage 1: vqvae_t2m.pth -> safetensors -> encode.
    attt2m(&["convert", "--vqvae", fixture("vqvae_t2m.pth").to_str().unwrap(), "--out", "vq.safetensors"], &dir);
    let io = WeightStore::open(&fixture("vqvae_t2m.io.safetensors")).unwrap();
    write_npy_f32(dir.join("motion.npy"), &squeeze(io.f32("motion").unwrap())).unwrap();
    attt2m(&["encode", "--vqvae", "vq.safetensors", "--motion", "motion.npy", "--out", "codes.json"], &dir);
    let got: Vec<i64> = serde_json::from_slice(&std::fs::read(dir.join("codes.json")).unwrap()).unwrap();
    let want: Vec<i64> = io.i32s("codes").unwrap().1.into_iter().map(i64::from).collect();
    assert_eq!(got, want, "codes from the converted VQ-VAE");

    // Stage 2: trans.pth (4 heads: a .pth carries no n_head) -> safetensors -> greedy sample.
    attt2m(&["convert", "--transformer", fixture("trans.pth").to_str().unwrap(), "--n-head", "4", "--out", "trans.safetensors"], &dir);
    let io = WeightStore::open(&fixture("trans.io.safetensors")).unwrap();
    write_npy_f32(dir.join("w.npy"), &io.f32("word_emb").unwrap()).unwrap();
    write_npy_f32(dir.join("s.npy"), &io.f32("clip_feature").unwrap()).unwrap();
    attt2m(&["sample", "--transformer", "trans.safetensors", "--word-features", "w.npy", "--sentence-feature", "s.npy", "--greedy", "--out", "ids.json"], &dir);
    let got: Vec<i64> = serde_json::from_slice(&std::fs::read(dir.join("ids.json")).unwrap()).unwrap();
    let want: Vec<i64> = io.i32s("greedy_ids").unwrap().1.into_iter().map(i64::from).collect();
    assert_eq!(got, want, "greedy ids from the converted transformer");
    let _ = std::fs::remove_dir_all(&dir);
}
