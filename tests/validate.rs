//! Issue 21, hostile input: one validator for `inspect`, `convert` and every load. Each case edits
//! a small synthetic bundle (one metadata value or one tensor) and checks that `inspect` calls it
//! INVALID naming the key or tensor at fault, that `Engine::load` refuses it with the same
//! message, and (for some) that the CLI refuses it before it touches a GPU.

use attt2m::backend::CpuBackend;
use attt2m::cli::inspect;
use attt2m::engine::Engine;
use attt2m::io::bundle::Dataset;
use attt2m::io::convert::{cast_floats_f16, convert, keeps_f32, ConvertOptions};
use attt2m::io::npy::write_npy_f32;
use attt2m::io::schema::{expected_keys, validate_table, Component, ShapeTable};
use attt2m::io::synth::synth_bundle;
use attt2m::io::tokenizer::ClipTokenizer;
use attt2m::io::weights::{write_safetensors, DType, StoredTensor, WeightStore};
use attt2m::Tensor;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

type Tensors = BTreeMap<String, StoredTensor>;
type Meta = BTreeMap<String, String>;

fn dir() -> &'static Path {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| {
        let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("validate");
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("codes.json"), "[1, 2, 3]\n").unwrap();
        write_npy_f32(d.join("feats.npy"), &Tensor::zeros(&[8, 263])).unwrap();
        d
    })
}

/// The small synthetic bundle (CLIP, VQ-VAE, transformer, t2m statistics), made once.
fn small() -> &'static (Tensors, Meta) {
    static B: OnceLock<(Tensors, Meta)> = OnceLock::new();
    B.get_or_init(|| synth_bundle(Dataset::T2m, 7, true))
}

/// The small bundle with `edit` applied, written as `name.safetensors`.
fn variant(name: &str, edit: impl FnOnce(&mut Tensors, &mut Meta)) -> PathBuf {
    let (mut t, mut m) = small().clone();
    edit(&mut t, &mut m);
    let p = dir().join(format!("{name}.safetensors"));
    write_safetensors(&p, &t, &m).unwrap();
    p
}

fn meta(key: &'static str, value: &'static str) -> impl FnOnce(&mut Tensors, &mut Meta) {
    move |_, m| {
        m.insert(key.into(), value.into());
    }
}

/// Sets element `flat` of float tensor `name` (keeping its dtype).
fn poke(t: &mut Tensors, name: &str, flat: usize, v: f32) {
    let s = &t[name];
    let mut vals = s.to_f32();
    vals[flat] = v;
    let shape = s.shape.clone();
    let f16 = s.dtype == DType::F16;
    t.insert(name.into(), if f16 { StoredTensor::from_f16(&shape, &vals) } else { StoredTensor::from_f32(&shape, &vals) });
}

/// Swaps the first two dims of a tensor (a transposed matrix; for a conv, out and in channels).
fn transpose(t: &mut Tensors, name: &str) {
    let s = &t[name];
    let (r, c) = (s.shape[0], s.shape[1]);
    let inner: usize = s.shape[2..].iter().product();
    let v = s.to_f32();
    let mut out = vec![0f32; v.len()];
    for i in 0..r {
        for j in 0..c {
            let (src, dst) = ((i * c + j) * inner, (j * r + i) * inner);
            out[dst..dst + inner].copy_from_slice(&v[src..src + inner]);
        }
    }
    let mut shape = s.shape.clone();
    shape.swap(0, 1);
    t.insert(name.into(), StoredTensor::from_f32(&shape, &out));
}

/// `inspect` calls the file INVALID and `Engine::load` refuses it with the same message, which
/// is returned; `count` problems are reported (when given).
fn refused(path: &Path, count: Option<usize>) -> String {
    let (text, verdict) = inspect::report(path).unwrap();
    let inspected = verdict.expect_err("inspect called the file valid").to_string();
    assert!(text.contains("schema: INVALID"), "{text}");
    let store = WeightStore::open(path).unwrap();
    let loaded = match Engine::load(CpuBackend::new(), &store, ClipTokenizer::embedded().unwrap()) {
        Ok(_) => panic!("{}: Engine::load accepted what inspect refused:\n{inspected}", path.display()),
        Err(e) => e,
    };
    assert_eq!(loaded.to_string(), inspected, "inspect and Engine::load disagree");
    if let Some(n) = count {
        match loaded {
            attt2m::Error::Schema { problems, .. } => assert_eq!(problems.len(), n, "{inspected}"),
            other => panic!("not a schema error: {other}"),
        }
    }
    inspected
}

fn has(msg: &str, needles: &[&str]) {
    for n in needles {
        assert!(msg.contains(n), "`{n}` not in:\n{msg}");
    }
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    // Any GPU work fails loudly: a refusal that names the input came before it.
    c.env("ATTT2M_ADAPTER", "no-such-adapter").current_dir(dir());
    c
}

/// Runs the CLI, which must fail; returns stderr.
fn cli_fails(args: &[&str]) -> String {
    let o = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{args:?} succeeded:\n{err}");
    assert!(!err.contains("no-such-adapter") && !err.contains("panicked"), "{args:?}:\n{err}");
    err
}

#[test]
fn the_valid_bundle_passes_everywhere() {
    let p = variant("valid", |_, _| {});
    let (text, verdict) = inspect::report(&p).unwrap();
    verdict.unwrap();
    assert!(text.contains("schema: OK"), "{text}");
    let store = WeightStore::open(&p).unwrap();
    Engine::load(CpuBackend::new(), &store, ClipTokenizer::embedded().unwrap()).unwrap();
    // The CLI gets past validation to the (missing) adapter.
    let o = bin().args(["generate", "--weights"]).arg(&p).args(["--text", "walk", "--out", "v.bvh"]).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such-adapter"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn sizes_the_model_cannot_run_are_named_by_their_metadata_key() {
    let e = refused(&variant("dgr0", meta("dilation_growth_rate", "0")), None);
    has(&e, &["dilation_growth_rate >= 1", "dilation_growth_rate = 0 (metadata `dilation_growth_rate`)"]);
    let e = refused(&variant("dgr-huge", meta("dilation_growth_rate", "4294967295")), None);
    has(&e, &["pow(dilation_growth_rate, depth - 1) <= 4096", "4294967295"]);
    // Beyond i64: an error, not a wrapped value or an overflow panic.
    let e = refused(&variant("nhead-huge", meta("n_head", "18446744073709551615")), None);
    has(&e, &["n_head = 18446744073709551615 is too large"]);
    let e = refused(&variant("nhead3", meta("n_head", "3")), None);
    has(&e, &["`embed_dim % n_head == 0` fails: embed_dim = 64 (`trans_base.tok_emb.weight` dim 1), n_head = 3 (metadata `n_head`)"]);
    assert!(!e.contains("not a multiple") && !e.contains("n_head <= 128"), "one blame per symbol:\n{e}");
    let e = refused(&variant("nhead0", meta("n_head", "0")), None);
    has(&e, &["`n_head >= 1` fails"]);
    assert!(!e.contains("division by zero"), "{e}");
    let e = refused(&variant("bpst3", meta("bpst_heads", "3")), None);
    has(&e, &["`128 % bpst_heads == 0` fails", "metadata `bpst_heads`"]);
    let e = refused(&variant("stride", meta("stride_t", "3")), None);
    has(&e, &["metadata `stride_t` = 3 but the shapes give stride_t = 2 (`vqvae.encoder.model.2.0.weight` dim 2)"]);
    // block_size: metadata must agree with the positional tables; without any, it is bounded.
    let e = refused(&variant("block-table", meta("block_size", "100000")), None);
    has(&e, &["metadata `block_size` = 100000 but the shapes give block_size = 51"]);
    let e = refused(
        &variant("block-none", |t, m| {
            t.retain(|k, _| !k.ends_with("attn.mask") && !k.starts_with("trans_base.pos_embed"));
            m.insert("block_size".into(), "100000".into());
        }),
        None,
    );
    has(&e, &["`block_size <= 1024` fails: block_size = 100000 (metadata `block_size`)"]);
    // A VQ-VAE of 9 complete down stages (2^9 frames per code).
    let (_, mut vq) = attt2m::io::synth::synth_configs(Dataset::T2m, true).into_iter().find(|(_, c)| c.component == Component::Vqvae).unwrap();
    vq.symbols.insert("down_t".into(), 9);
    let table: ShapeTable = expected_keys(&vq).unwrap().into_iter().map(|k| (k.name, (DType::F32, k.shape))).collect();
    let e = validate_table(Component::Vqvae, Path::new("deep"), &table, &Meta::new()).unwrap_err().to_string();
    has(&e, &["`down_t <= 8` fails: down_t = 9 (count of `vqvae.encoder.model.{i}.0.weight`)"]);
}

#[test]
fn metadata_must_agree_with_the_tensors() {
    let e = refused(&variant("kit", meta("dataset", "kit")), Some(1));
    has(&e, &["metadata `dataset` = kit (251-d features), but the VQ-VAE decodes 263 channels"]);
    let e = refused(&variant("dataset-bogus", meta("dataset", "mocap")), Some(1));
    has(&e, &["metadata `dataset` = \"mocap\" is neither t2m nor kit"]);
    let e = refused(&variant("config", meta("config.vqvae", "{not json")), Some(1));
    has(&e, &["metadata `config.vqvae` is not a JSON object of sizes"]);
    let e = refused(&variant("no-trans", |t, _| t.retain(|k, _| !k.starts_with("trans_"))), None);
    has(&e, &["metadata `components` lists transformer, but the file holds no transformer tensors"]);
    // The CLI says the same (and no GPU was touched).
    let p = dir().join("no-trans.safetensors");
    let err = cli_fails(&["generate", "--weights", p.to_str().unwrap(), "--text", "walk", "--out", "x.bvh"]);
    assert!(err.contains(&e), "CLI and inspect disagree:\n{err}\nvs\n{e}");
}

#[test]
fn a_transposed_tensor_is_reported_as_that_tensor_alone() {
    // Each of these is the tensor a symbol is read from: read blindly, it made every correct
    // tensor using the symbol look mis-shaped (or stopped inference).
    let cases = [
        ("trans_base.blocks.0.mlp.0.weight", "expected shape [256, 64], got [64, 256] (transposed)"),
        ("trans_base.tok_emb.weight", "expected shape [66, 64], got [64, 66] (transposed)"),
        ("vqvae.quantizer.codebook", "expected shape [64, 32], got [32, 64] (transposed)"),
        ("vqvae.encoder.model.0.weight", "expected shape [64, 640, 3], got [640, 64, 3]"),
        ("clip.token_embedding.weight", "expected shape [49408, 64], got [64, 49408] (transposed)"),
    ];
    for (name, want) in cases {
        let e = refused(&variant(&format!("t-{name}"), |t, _| transpose(t, name)), Some(1));
        has(&e, &[&format!("tensor `{name}`: {want}")]);
    }
    // Not a symbol source: reported alone as before.
    let e = refused(&variant("t-mlp2", |t, _| transpose(t, "trans_head.blocks.1.mlp.2.weight")), Some(1));
    has(&e, &["tensor `trans_head.blocks.1.mlp.2.weight`: expected shape [64, 256], got [256, 64] (transposed)"]);
}

#[test]
fn non_finite_weights_are_named_with_their_index() {
    let key = "trans_base.blocks.1.attn.key.weight";
    let p = variant("nan-key", |t, _| poke(t, key, 3 * 64 + 17, f32::NAN));
    let e = refused(&p, Some(1));
    has(&e, &["tensor `trans_base.blocks.1.attn.key.weight`: nan at [3, 17]"]);
    let err = cli_fails(&["generate", "--weights", p.to_str().unwrap(), "--text", "walk", "--out", "x.bvh"]);
    assert!(err.contains(&e), "{err}");
    let err = cli_fails(&["sample", "--transformer", p.to_str().unwrap(), "--clip", p.to_str().unwrap(), "--text", "walk", "--greedy", "--out", "x.json"]);
    assert!(err.contains("nan at [3, 17]"), "{err}");
    // A 3-D conv weight, -inf.
    let e = refused(&variant("ninf-conv", |t, _| poke(t, "vqvae.decoder.model.0.weight", (5 * 32 + 6) * 3 + 2, f32::NEG_INFINITY)), Some(1));
    has(&e, &["tensor `vqvae.decoder.model.0.weight`: -inf at [5, 6, 2]"]);
    let err = cli_fails(&["decode", "--vqvae", dir().join("ninf-conv.safetensors").to_str().unwrap(), "--codes", "codes.json", "--out", "x.npy"]);
    assert!(err.contains("-inf at [5, 6, 2]"), "{err}");
    // f16 weights: the f16 scan.
    let e = refused(
        &variant("inf-f16", |t, _| {
            cast_floats_f16(t, keeps_f32);
            poke(t, "clip.transformer.resblocks.1.mlp.c_fc.weight", 64 + 1, f32::INFINITY);
        }),
        Some(1),
    );
    has(&e, &["tensor `clip.transformer.resblocks.1.mlp.c_fc.weight`: inf at [1, 1]"]);
    // An all-inf codebook.
    let e = refused(
        &variant("inf-codebook", |t, _| {
            let n = t["vqvae.quantizer.codebook"].numel();
            t.insert("vqvae.quantizer.codebook".into(), StoredTensor::from_f32(&[64, 32], &vec![f32::INFINITY; n]));
        }),
        Some(1),
    );
    has(&e, &["tensor `vqvae.quantizer.codebook`: inf at [0, 0]"]);
}

#[test]
fn bundle_statistics_must_be_usable() {
    let e = refused(&variant("nan-mean", |t, _| poke(t, "mean", 5, f32::NAN)), Some(1));
    has(&e, &["stats: `mean` is nan at [5] (a mean must be finite)"]);
    let e = refused(&variant("zero-std", |t, _| poke(t, "std", 7, 0.0)), Some(1));
    has(&e, &["stats: `std` is 0 at [7] (a standard deviation must be finite and > 0)"]);
    let e = refused(&variant("neg-std", |t, _| poke(t, "std", 9, -1.0)), Some(1));
    has(&e, &["stats: `std` is -1 at [9]"]);
}

/// `ones.npy`, `zeros.npy`, `std0.npy` (0 at 7) and `nan.npy` (NaN at 4), 263 values each.
fn stats_files() -> &'static (PathBuf, PathBuf, PathBuf, PathBuf) {
    static F: OnceLock<(PathBuf, PathBuf, PathBuf, PathBuf)> = OnceLock::new();
    F.get_or_init(make_stats_files)
}

fn make_stats_files() -> (PathBuf, PathBuf, PathBuf, PathBuf) {
    let d = dir();
    let ones = d.join("ones.npy");
    write_npy_f32(&ones, &Tensor::new(vec![263], vec![1.0; 263]).unwrap()).unwrap();
    let zeros = d.join("zeros.npy");
    write_npy_f32(&zeros, &Tensor::new(vec![263], vec![0.0; 263]).unwrap()).unwrap();
    let mut v = vec![1.0; 263];
    v[7] = 0.0;
    let std0 = d.join("std0.npy");
    write_npy_f32(&std0, &Tensor::new(vec![263], v).unwrap()).unwrap();
    let mut v = vec![1.0; 263];
    v[4] = f32::NAN;
    let nan = d.join("nan.npy");
    write_npy_f32(&nan, &Tensor::new(vec![263], v).unwrap()).unwrap();
    (ones, zeros, std0, nan)
}

#[test]
fn statistics_files_are_blamed_by_name_before_any_gpu_work() {
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (ones, zeros, std0, nan) = stats_files();
    let (ones, zeros, std0, nan) = (s(ones), s(zeros), s(std0), s(nan));
    let vq = s(&variant("stats-vq", |_, _| {}));
    let cases: [(Vec<&str>, String); 6] = [
        (vec!["decode", "--vqvae", &vq, "--codes", "codes.json", "--out", "x.npy", "--mean", &zeros, "--std", &std0], "std0.npy: std is 0 at [7]".into()),
        (vec!["decode", "--vqvae", &vq, "--codes", "codes.json", "--out", "x.npy", "--mean", &zeros, "--std", &nan], "nan.npy: std is nan at [4]".into()),
        (vec!["decode", "--vqvae", &vq, "--codes", "codes.json", "--out", "x.npy", "--mean", &nan, "--std", &ones], "nan.npy: mean is nan at [4]".into()),
        (vec!["encode", "--vqvae", &vq, "--motion", "feats.npy", "--out", "x.json", "--mean", &zeros, "--std", &std0], "std0.npy: std is 0 at [7]".into()),
        (vec!["joints", "--features", "feats.npy", "--out", "x.bvh", "--mean", &zeros, "--std", &std0], "std0.npy: std is 0 at [7]".into()),
        (vec!["joints", "--features", "feats.npy", "--out", "x.bvh", "--mean", &nan, "--std", &ones], "nan.npy: mean is nan at [4]".into()),
    ];
    for (args, want) in cases {
        let err = cli_fails(&args);
        assert!(err.contains(&want), "{args:?}: `{want}` not in\n{err}");
        assert!(!err.contains("motion") && !err.contains("joint positions"), "blamed on the motion:\n{err}");
        assert!(!dir().join("x.npy").exists() && !dir().join("x.bvh").exists());
    }
    // The library says the same without a file name.
    let std = Tensor::new(vec![263], { let mut v = vec![1.0; 263]; v[7] = -0.5; v }).unwrap();
    let e = attt2m::io::motion::denormalize(&Tensor::zeros(&[4, 263]), &Tensor::zeros(&[263]), &std).unwrap_err().to_string();
    has(&e, &["std is -0.5 at [7]"]);
}

#[test]
fn convert_refuses_bad_statistics_and_non_finite_inputs_and_writes_nothing() {
    let (ones, zeros, std0, nan) = stats_files();
    let fixture = |n: &str| Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/official").join(n);
    let out = dir().join("converted.safetensors");
    let opts = |mean: &Path, std: &Path| ConvertOptions {
        vqvae: Some(fixture("vqvae_t2m.pth")),
        mean: Some(mean.to_path_buf()),
        std: Some(std.to_path_buf()),
        out: out.clone(),
        ..Default::default()
    };
    let e = convert(&opts(nan, ones)).unwrap_err().to_string();
    has(&e, &["nan.npy: mean is nan at [4]"]);
    let e = convert(&opts(zeros, std0)).unwrap_err().to_string();
    has(&e, &["std0.npy: std is 0 at [7]"]);
    assert!(!out.exists());
    // A NaN in an input component is blamed on that input, before anything is written.
    let bad = variant("convert-nan", |t, _| poke(t, "trans_head.head.weight", 2, f32::NAN));
    let o = ConvertOptions { transformer: Some(bad.clone()), out: out.clone(), ..Default::default() };
    let e = convert(&o).unwrap_err().to_string();
    has(&e, &["convert-nan.safetensors", "tensor `trans_head.head.weight`: nan at [0, 2]"]);
    // And a size the model cannot run (here from the --n-head override).
    let good = variant("convert-good", |_, _| {});
    let o = ConvertOptions { transformer: Some(good), n_head: Some(3), out: out.clone(), ..Default::default() };
    let e = convert(&o).unwrap_err().to_string();
    has(&e, &["`embed_dim % n_head == 0` fails"]);
    assert!(!out.exists());
}

#[test]
fn stage_commands_refuse_what_inspect_refuses() {
    let p = variant("stage-dgr0", meta("dilation_growth_rate", "0"));
    let e = refused(&p, None);
    let p = p.to_str().unwrap();
    for args in [
        vec!["decode", "--vqvae", p, "--codes", "codes.json", "--out", "x.npy"],
        vec!["decode", "--cpu", "--vqvae", p, "--codes", "codes.json", "--out", "x.npy"],
        vec!["embed-text", "--clip", p, "--out", "x.safetensors", "walk"],
    ] {
        let err = cli_fails(&args);
        assert!(err.contains(&e), "{args:?}:\n{err}\nvs inspect:\n{e}");
    }
    // A file valid for inspect that lacks what a command loads.
    let vq = variant("vq-only", |t, m| {
        t.retain(|k, _| k.starts_with("vqvae."));
        m.retain(|k, _| !k.starts_with("config.") && k != "components");
    });
    inspect::report(&vq).unwrap().1.unwrap();
    let err = cli_fails(&["sample", "--transformer", vq.to_str().unwrap(), "--clip", vq.to_str().unwrap(), "--text", "x", "--greedy", "--out", "x.json"]);
    assert!(err.contains("holds no transformer weights (components found: vqvae)"), "{err}");
}
