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
