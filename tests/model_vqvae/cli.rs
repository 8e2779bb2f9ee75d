//! `attt2m encode | decode | reconstruct` through their library entry points: happy paths on
//! the GPU and the reference, and failures that must leave no output file.

use crate::harness::lock;
use crate::{fixture, open};
use attt2m::cli::vq::*;
use attt2m::io::npy::{read_npy_f32, write_npy_f32};
use attt2m::{Rng, Tensor};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vq-cli");
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

fn weights() -> PathBuf {
    fixture("official/vqvae_t2m.weights.safetensors")
}

fn stats() -> StatsArgs {
    StatsArgs { mean: Some(fixture("humanml3d/Mean.npy")), std: Some(fixture("humanml3d/Std.npy")) }
}

fn cpu() -> DeviceArgs {
    DeviceArgs { cpu: true, ..Default::default() }
}

/// The golden fixture motion (normalised) as a (1, T, C) `.npy`.
fn golden_motion(name: &str) -> PathBuf {
    let p = tmp(name);
    write_npy_f32(&p, &open("official/vqvae_t2m.io.safetensors").f32("motion").unwrap()).unwrap();
    p
}

#[test]
fn encode_decode_reconstruct_golden_motion() {
    let motion = golden_motion("golden.npy");
    let want: Vec<u32> = open("official/vqvae_t2m.io.safetensors").i32s("codes").unwrap().1.iter().map(|&c| c as u32).collect();
    let codes = tmp("golden_codes.json");
    let _g = lock();
    run_encode(&EncodeArgs { vqvae: Some(weights()), weights: None, motion: Some(motion.clone()), features: None, out: codes.clone(), stats: StatsArgs::default(), device: DeviceArgs::default() }).unwrap();
    assert_eq!(read_codes(&codes).unwrap(), want);
    let text = std::fs::read_to_string(&codes).unwrap();
    assert!(text.trim_start().starts_with('[') && text.trim_end().ends_with(']'), "{text}");
    let out = tmp("golden_decoded.npy");
    run_decode(&DecodeArgs { vqvae: weights(), codes: codes.clone(), out: out.clone(), stats: StatsArgs::default(), device: cpu() }).unwrap();
    let dec = read_npy_f32(&out).unwrap();
    let want_dec = open("official/vqvae_t2m.io.safetensors").f32("decoded").unwrap();
    assert_eq!(dec.shape, vec![64, 263]);
    let err = dec.data.iter().zip(&want_dec.data).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(err < 1e-4, "decoded max abs {err}");
    let args = ReconstructArgs { vqvae: weights(), motion, out: None, codes_out: None, stats: StatsArgs::default(), device: DeviceArgs::default() };
    let r = reconstruct(&args).unwrap();
    assert_eq!(r.codes, want);
    assert_eq!((r.frames_in, r.frames_out), (64, 64));
    run_reconstruct(&args).unwrap();
}

#[test]
fn real_clip_with_statistics_and_npy_codes() {
    let clip = fixture("humanml3d/012314_features.npy");
    let codes = tmp("clip_codes.json");
    let _g = lock();
    run_encode(&EncodeArgs { vqvae: Some(weights()), weights: None, motion: Some(clip.clone()), features: None, out: codes.clone(), stats: stats(), device: DeviceArgs::default() }).unwrap();
    let ids = read_codes(&codes).unwrap();
    assert_eq!(ids.len(), 42);
    // The same ids as an int64 .npy decode to the same de-normalised features.
    let npy = tmp("clip_codes.npy");
    write_i64_npy(&npy, &ids);
    let (a, b) = (tmp("clip_a.npy"), tmp("clip_b.npy"));
    run_decode(&DecodeArgs { vqvae: weights(), codes: codes.clone(), out: a.clone(), stats: stats(), device: DeviceArgs::default() }).unwrap();
    run_decode(&DecodeArgs { vqvae: weights(), codes: npy, out: b.clone(), stats: stats(), device: DeviceArgs::default() }).unwrap();
    let (a, b) = (read_npy_f32(&a).unwrap(), read_npy_f32(&b).unwrap());
    assert_eq!(a.shape, vec![168, 263]);
    assert_eq!(a.data, b.data);
    let rec_out = tmp("clip_rec.npy");
    let codes_out = tmp("clip_rec_codes.json");
    let args = ReconstructArgs { vqvae: weights(), motion: clip, out: Some(rec_out.clone()), codes_out: Some(codes_out.clone()), stats: stats(), device: DeviceArgs::default() };
    run_reconstruct(&args).unwrap();
    assert_eq!(read_codes(&codes_out).unwrap(), ids);
    assert_eq!(read_npy_f32(&rec_out).unwrap().data, a.data, "reconstruct = decode(encode), de-normalised");
    let r = reconstruct(&args).unwrap();
    assert!(r.mse.is_finite() && r.max_abs.is_finite());
}

/// A minimal little-endian int64 `.npy` writer (the crate only writes f32 arrays).
fn write_i64_npy(path: &std::path::Path, ids: &[u32]) {
    let mut header = format!("{{'descr': '<i8', 'fortran_order': False, 'shape': ({},), }}", ids.len());
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    for &i in ids {
        bytes.extend((i as i64).to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn failures_leave_no_output() {
    let mut rng = Rng::new(5);
    // 251-d motion into the 263-d model.
    let kit = tmp("kit_motion.npy");
    write_npy_f32(&kit, &rng.tensor(&[16, 251], 1.0)).unwrap();
    let out = tmp("never.json");
    let e = run_encode(&EncodeArgs { vqvae: Some(weights()), weights: None, motion: Some(kit), features: None, out: out.clone(), stats: StatsArgs::default(), device: cpu() }).unwrap_err();
    assert!(format!("{e:#}").contains("251"), "{e:#}");
    assert!(!out.exists());
    // Too short, and non-finite.
    let short = tmp("short.npy");
    write_npy_f32(&short, &rng.tensor(&[3, 263], 1.0)).unwrap();
    assert!(run_encode(&EncodeArgs { vqvae: Some(weights()), weights: None, motion: Some(short), features: None, out: out.clone(), stats: StatsArgs::default(), device: cpu() }).is_err());
    let mut m = rng.tensor(&[8, 263], 1.0);
    m.data[100] = f32::NAN;
    let nan = tmp("nan.npy");
    write_npy_f32(&nan, &m).unwrap();
    let e = run_encode(&EncodeArgs { vqvae: Some(weights()), weights: None, motion: Some(nan.clone()), features: None, out: out.clone(), stats: StatsArgs::default(), device: cpu() }).unwrap_err();
    assert!(format!("{e:#}").contains("non-finite"), "{e:#}");
    assert!(!out.exists());
    // Only one of --mean / --std.
    let half = StatsArgs { mean: Some(fixture("humanml3d/Mean.npy")), std: None };
    let e = run_encode(&EncodeArgs { vqvae: Some(weights()), weights: None, motion: Some(fixture("humanml3d/012314_features.npy")), features: None, out: out.clone(), stats: half, device: cpu() }).unwrap_err();
    assert!(format!("{e:#}").contains("--mean and --std"), "{e:#}");
    assert!(!out.exists());
    // Codes: out of range, negative, empty, not integers.
    let npy_out = tmp("never.npy");
    for (name, text, needle) in [("range.json", "[1, 2, 64]", "64"), ("neg.json", "[3, -1]", "-1"), ("empty.json", "[]", "empty"), ("float.json", "[1.5]", "not an integer"), ("obj.json", "{\"a\": 1}", "JSON array")] {
        let p = tmp(name);
        std::fs::write(&p, text).unwrap();
        let e = run_decode(&DecodeArgs { vqvae: weights(), codes: p, out: npy_out.clone(), stats: StatsArgs::default(), device: cpu() }).unwrap_err();
        assert!(format!("{e:#}").contains(needle), "{name}: {e:#}");
        assert!(!npy_out.exists(), "{name}");
    }
    let neg = tmp("neg.npy");
    write_i64_npy(&neg, &[]);
    let e = run_decode(&DecodeArgs { vqvae: weights(), codes: neg, out: npy_out.clone(), stats: StatsArgs::default(), device: cpu() }).unwrap_err();
    assert!(format!("{e:#}").contains("empty"), "{e:#}");
    // A float .npy where ids are expected.
    let f = tmp("float_codes.npy");
    write_npy_f32(&f, &Tensor::zeros(&[3])).unwrap();
    assert!(run_decode(&DecodeArgs { vqvae: weights(), codes: f, out: npy_out.clone(), stats: StatsArgs::default(), device: cpu() }).is_err());
    assert!(!npy_out.exists());
    // Reconstruct of a bad motion writes neither output.
    let (ro, rc) = (tmp("never_rec.npy"), tmp("never_rec.json"));
    let args = ReconstructArgs { vqvae: weights(), motion: nan, out: Some(ro.clone()), codes_out: Some(rc.clone()), stats: StatsArgs::default(), device: cpu() };
    assert!(run_reconstruct(&args).is_err());
    assert!(!ro.exists() && !rc.exists());
    // Missing weights file.
    let e = run_decode(&DecodeArgs { vqvae: tmp("nope.safetensors"), codes: tmp("nope.json"), out: npy_out.clone(), stats: StatsArgs::default(), device: cpu() }).unwrap_err();
    assert!(format!("{e:#}").contains("nope"), "{e:#}");
}
