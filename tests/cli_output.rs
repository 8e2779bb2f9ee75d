//! Standard output that fails: a reader that goes away ends the command quietly, a full device is
//! an error message and a non-zero exit; neither panics.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_attt2m"))
}

#[test]
fn a_closed_pipe_ends_quietly() {
    let words: Vec<String> = (0..5000).map(|i| i.to_string()).collect();
    let mut child = bin().arg("tokenize").args(&words).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut first).unwrap();
    assert!(!first.is_empty());
    // The reader (like `head -1`) has closed its end here.
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}: {err}", out.status);
    assert!(!err.contains("panicked") && err.trim().is_empty(), "{err}");
}

#[test]
fn a_full_device_is_an_error() {
    if !std::path::Path::new("/dev/full").exists() {
        panic!("this test needs /dev/full (Linux)");
    }
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let words: Vec<String> = (0..2000).map(|i| i.to_string()).collect();
    let out = bin().arg("tokenize").args(&words).stdout(full).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a failed write must not exit 0");
    assert!(err.contains("writing to standard output") && err.contains("No space left"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn size_arguments_are_bounded_before_anything_is_allocated() {
    for args in [
        &["plan", "--batch", "18446744073709551615"][..],
        &["plan", "--batch", "1000000000"],
        &["plan", "--batch", "0"],
        &["bench", "--reps", "0"],
        &["bench", "--e2e-only", "--batches", "1,0"],
        &["generate", "--samples", "100000", "--text", "x", "--out", "never.bvh"],
    ] {
        let out = bin().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        // clap names the flag; the parser says what is allowed.
        let flag = args.iter().find(|a| a.starts_with("--") && ["--batch", "--reps", "--batches", "--samples"].contains(a)).unwrap();
        assert!(err.contains(flag) && err.contains("is outside"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!std::path::Path::new("never.bvh").exists());
}

#[test]
fn no_driver_noise_without_a_runtime_dir() {
    // Mesa complains about an unset XDG_RUNTIME_DIR on every run; the binary gives it one.
    let out = bin().arg("adapters").env_remove("XDG_RUNTIME_DIR").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
}

#[test]
fn inputs_that_are_not_files_are_named() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-output-fifo");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("f.npy");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success(), "mkfifo");
    // A FIFO would block a reader forever; a directory is not "no such device".
    for (args, needle) in [
        (vec!["inspect", fifo.to_str().unwrap()], "not a regular file"),
        (vec!["joints", "--features", fifo.to_str().unwrap(), "--out", "x.bvh"], "not a regular file"),
        (vec!["inspect", dir.to_str().unwrap()], "is a directory"),
        (vec!["generate", "--weights", dir.to_str().unwrap(), "--text", "x", "--out", "x.bvh"], "is a directory"),
    ] {
        let mut child = bin().args(&args).current_dir(&dir).stderr(Stdio::piped()).spawn().unwrap();
        let t0 = std::time::Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if t0.elapsed() > std::time::Duration::from_secs(20) {
                let _ = child.kill();
                panic!("{args:?} blocked");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert!(!status.success(), "{args:?}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // A missing file: the OS error once, not twice.
    let out = bin().args(["inspect", "no-such-file.safetensors"]).current_dir(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.matches("No such file").count() == 1, "{err}");
    let pth = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official/trans.pth");
    let out = bin().args(["generate", "--weights", pth, "--text", "x", "--out", "x.bvh"]).current_dir(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("attt2m convert"), "a .pth given as weights: {err}");
}

#[test]
fn contradictory_sampling_options_are_refused() {
    for flag in [["--temperature", "0.5"], ["--top-k", "5"]] {
        let out = bin().args(["generate", "--greedy", flag[0], flag[1], "--text", "x", "--out", "never.bvh"]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("--greedy") && err.contains(flag[0]), "{err}");
    }
}

/// A little-endian int64 `.npy` of `shape` holding `vals`.
fn int64_npy(path: &std::path::Path, shape: &str, vals: &[i64]) {
    let mut header = format!("{{'descr': '<i8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in vals {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn empty_motions_and_batches_of_codes_are_refused() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-output-empty");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // 0 frames of features: no 0-frame BVH (or any other format) is written.
    attt2m::io::npy::write_npy_f32(dir.join("zero.npy"), &attt2m::Tensor::zeros(&[0, 263])).unwrap();
    for out in ["z.bvh", "z.json", "z.npy"] {
        let o = bin().args(["joints", "--features", "zero.npy", "--out", out]).current_dir(&dir).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("no frames"), "{out}: {err}");
        assert!(!dir.join(out).exists(), "{out} was written");
    }
    // A (2, 3) array of codes is two sequences, not one to flatten.
    int64_npy(&dir.join("codes.npy"), "(2, 3)", &[1, 2, 3, 4, 5, 6]);
    let vq = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official/vqvae_t2m.weights.safetensors");
    let o = bin().args(["decode", "--vqvae", vq, "--codes", "codes.npy", "--out", "d.npy"]).current_dir(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("[2, 3]") && err.contains("one sequence"), "{err}");
    assert!(!dir.join("d.npy").exists());
    // (1, N) is one sequence.
    int64_npy(&dir.join("one.npy"), "(1, 3)", &[1, 2, 3]);
    let o = bin().args(["decode", "--vqvae", vq, "--codes", "one.npy", "--out", "d.npy"]).current_dir(&dir).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
