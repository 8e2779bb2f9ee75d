//! `attt2m sample` end to end through its `run` function (CPU reference and GPU): JSON output,
//! argument rules and clear errors that leave no output file.

use attt2m::cli::sample::{run, SampleArgs};
use attt2m::io::npy::write_npy_f32;
use attt2m::io::weights::{write_safetensors, StoredTensor, WeightStore};
use attt2m::Tensor;
use clap::Parser;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official");

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    args: SampleArgs,
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-sample-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes the fixture's features as `.npy` (word `(1, 77, 512)`, sentence `(512,)`).
fn features(dir: &Path) -> (PathBuf, PathBuf, Vec<u32>) {
    let io = WeightStore::open(&Path::new(DIR).join("trans.io.safetensors")).unwrap();
    let (w, s) = (dir.join("w.npy"), dir.join("s.npy"));
    write_npy_f32(&w, &io.f32("word_emb").unwrap()).unwrap();
    write_npy_f32(&s, &io.f32("clip_feature").unwrap().reshape(&[512]).unwrap()).unwrap();
    let greedy = io.i32s("greedy_ids").unwrap().1.into_iter().map(|v| v as u32).collect();
    (w, s, greedy)
}

fn parse(dir: &Path, w: &Path, s: &Path, extra: &[&str]) -> Result<SampleArgs, clap::Error> {
    let trans = format!("{DIR}/trans.weights.safetensors");
    let out = dir.join("ids.json");
    let mut argv = vec!["sample", "--transformer", &trans, "--word-features", w.to_str().unwrap(), "--sentence-feature", s.to_str().unwrap(), "--out", out.to_str().unwrap()];
    argv.extend_from_slice(extra);
    Cli::try_parse_from(argv).map(|c| c.args)
}

#[test]
fn greedy_json_cpu_and_gpu() {
    let dir = tmp("greedy");
    let (w, s, greedy) = features(&dir);
    for extra in [&["--greedy", "--cpu"][..], &["--greedy"][..]] {
        let args = parse(&dir, &w, &s, extra).unwrap();
        run(&args).unwrap();
        let ids: Vec<u32> = serde_json::from_str(&std::fs::read_to_string(&args.out).unwrap()).unwrap();
        assert_eq!(ids, greedy, "{extra:?}");
    }
    // Paired with a VQ-VAE of the same code count.
    let vq = format!("{DIR}/vqvae_t2m.weights.safetensors");
    run(&parse(&dir, &w, &s, &["--greedy", "--cpu", "--vqvae", &vq]).unwrap()).unwrap();
}

#[test]
fn samples_are_arrays_of_arrays() {
    let dir = tmp("samples");
    let (w, s, _) = features(&dir);
    let args = parse(&dir, &w, &s, &["--seed", "7", "--samples", "3", "--top-k", "10", "--temperature", "0.9", "--max-tokens", "12", "--cpu"]).unwrap();
    run(&args).unwrap();
    let ids: Vec<Vec<u32>> = serde_json::from_str(&std::fs::read_to_string(&args.out).unwrap()).unwrap();
    assert_eq!(ids.len(), 3);
    assert!(ids.iter().all(|s| !s.is_empty() && s.len() <= 12 && s.iter().all(|&i| i < 64)));
}

#[test]
fn argument_rules() {
    let dir = tmp("args");
    let (w, s, _) = features(&dir);
    assert!(parse(&dir, &w, &s, &[]).is_err(), "--greedy or --seed is required");
    assert!(parse(&dir, &w, &s, &["--greedy", "--seed", "1"]).is_err());
    assert!(parse(&dir, &w, &s, &["--greedy", "--temperature", "0.5"]).is_err());
}

#[test]
fn bad_inputs_leave_no_output() {
    let dir = tmp("bad");
    let (w, s, _) = features(&dir);
    let check = |args: SampleArgs, needle: &str| {
        let _ = std::fs::remove_file(&args.out);
        let e = format!("{:#}", run(&args).unwrap_err());
        assert!(e.contains(needle), "`{needle}` not in: {e}");
        assert!(!args.out.exists(), "no output on error");
    };
    let bad_w = dir.join("bad_w.npy");
    write_npy_f32(&bad_w, &Tensor::zeros(&[2, 77, 512])).unwrap();
    check(parse(&dir, &bad_w, &s, &["--greedy", "--cpu"]).unwrap(), "(77, 512)");
    let short_w = dir.join("short_w.npy");
    write_npy_f32(&short_w, &Tensor::zeros(&[76, 512])).unwrap();
    check(parse(&dir, &short_w, &s, &["--greedy", "--cpu"]).unwrap(), "77 positions");
    let nan_s = dir.join("nan_s.npy");
    let mut t = Tensor::zeros(&[1, 512]);
    t.data[3] = f32::NAN;
    write_npy_f32(&nan_s, &t).unwrap();
    check(parse(&dir, &w, &nan_s, &["--greedy", "--cpu"]).unwrap(), "non-finite");
    let vq = dir.join("vq.safetensors");
    let mut m = BTreeMap::new();
    m.insert("vqvae.quantizer.codebook".to_string(), StoredTensor::from_f32(&[10, 4], &[0.0; 40]));
    write_safetensors(&vq, &m, &BTreeMap::new()).unwrap();
    check(parse(&dir, &w, &s, &["--greedy", "--cpu", "--vqvae", vq.to_str().unwrap()]).unwrap(), "10 codes");
    check(parse(&dir, &w, &dir.join("missing.npy"), &["--greedy", "--cpu"]).unwrap(), "missing.npy");
}

#[test]
fn clip_and_text_compute_the_features_themselves() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sample-clip");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let exe = env!("CARGO_BIN_EXE_attt2m");
    let bundle = dir.join("small.safetensors");
    let o = std::process::Command::new(exe).args(["synth", "--dataset", "t2m", "--seed", "3", "--small", "--out"]).arg(&bundle).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = "a person walks forward";
    // Features through embed-text, saved as .npy.
    let feats = dir.join("feats.safetensors");
    let o = std::process::Command::new(exe).args(["embed-text", "--clip"]).arg(&bundle).arg("--out").arg(&feats).arg(text).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let st = attt2m::io::weights::WeightStore::open(&feats).unwrap();
    let (w, s) = (st.f32("word_features").unwrap(), st.f32("sentence_features").unwrap());
    attt2m::io::npy::write_npy_f32(dir.join("w.npy"), &w).unwrap();
    attt2m::io::npy::write_npy_f32(dir.join("s.npy"), &s).unwrap();
    let run = |extra: &[&str], out: &str| {
        let o = std::process::Command::new(exe)
            .args(["sample", "--transformer"])
            .arg(&bundle)
            .args(["--greedy", "--max-tokens", "6", "--out", out])
            .args(extra)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(dir.join(out)).unwrap()
    };
    let from_text = run(&["--clip", bundle.to_str().unwrap(), "--text", text], "a.json");
    let from_npy = run(&["--word-features", "w.npy", "--sentence-feature", "s.npy"], "b.json");
    assert_eq!(from_text, from_npy);
    let ids: Vec<u32> = serde_json::from_str(&from_text).unwrap();
    assert!(!ids.is_empty() && ids.len() <= 6);
}
