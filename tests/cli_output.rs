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
