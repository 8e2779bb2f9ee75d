//! `attt2m selftest --quick --json` on this adapter: every row passes, rows carry the model's
//! operator names, and the header says which kernels run and why.

use std::process::Command;

#[test]
fn selftest_json_names_the_models_operators() {
    let o = Command::new(env!("CARGO_BIN_EXE_attt2m")).args(["selftest", "--quick", "--json"]).env("ATTT2M_TUNE", "0").output().unwrap();
    assert!(o.status.success(), "selftest failed: {}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("selftest --json prints JSON");
    assert_eq!(j["pass"], true);
    assert!(j["runs"].as_str().unwrap().contains("adapter profile"), "{}", j["runs"]);
    assert!(j["subgroups"].is_string());
    let rows = j["operators"].as_array().unwrap();
    let ops: Vec<&str> = rows.iter().map(|r| r["op"].as_str().unwrap()).collect();
    for name in ["body-part attention", "cross-attention", "causal self-attention", "GELU", "QuickGELU", "ReLU", "LeakyReLU", "GRU step", "layernorm", "temporal conv", "codebook nearest-neighbour"] {
        assert!(ops.contains(&name), "no `{name}` row in {ops:?}");
    }
    assert!(!ops.iter().any(|o| *o == "attention" || *o == "activation"), "kernel-group names as operators: {ops:?}");
    // Self-attention rows say whether they are a decode or a prefill step.
    for r in rows.iter().filter(|r| r["op"] == "causal self-attention") {
        let shape = r["shape"].as_str().unwrap();
        assert!(shape.starts_with("decode") || shape.starts_with("prefill") || shape.starts_with("CLIP"), "{shape}");
    }
    assert!(rows.iter().all(|r| r["pass"] == true));
}

#[test]
fn bench_without_the_reference_claims_no_pass() {
    let o = Command::new(env!("CARGO_BIN_EXE_attt2m")).args(["bench", "--no-reference", "--reps", "1", "--filter", "softmax", "--json"]).output().unwrap();
    assert!(o.status.success(), "bench failed: {}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("bench --json prints JSON");
    let rows = j["kernels"].as_array().unwrap();
    assert!(!rows.is_empty());
    for r in rows {
        assert!(r["pass"].is_null() && r["max_abs_err"].is_null(), "an unchecked row must not say pass: {r}");
    }
}

#[test]
fn an_unreadable_shader_dir_is_an_error_naming_the_file() {
    // ATTT2M_SHADER_DIR without one of the shaders: the device is not opened on the embedded
    // copies; the error names the missing file.
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("shader-dir-cli");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for (stem, src) in attt2m::gpu::shaders::SOURCES.iter().filter(|(s, _)| *s != "copy") {
        std::fs::write(dir.join(format!("{stem}.wgsl")), src).unwrap();
    }
    let o = Command::new(env!("CARGO_BIN_EXE_attt2m")).args(["selftest", "--quick"]).env("ATTT2M_SHADER_DIR", &dir).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "selftest ran without shaders/copy.wgsl in ATTT2M_SHADER_DIR");
    assert!(stderr.contains(&dir.join("copy.wgsl").display().to_string()), "the error should name the missing file: {stderr}");
    // With it there, the directory's shaders run.
    std::fs::write(dir.join("copy.wgsl"), attt2m::gpu::shaders::source("copy")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_attt2m")).args(["bench", "--no-reference", "--reps", "1", "--filter", "softmax"]).env("ATTT2M_SHADER_DIR", &dir).output().unwrap();
    assert!(o.status.success(), "bench on a full shader directory failed: {}", String::from_utf8_lossy(&o.stderr));
}
