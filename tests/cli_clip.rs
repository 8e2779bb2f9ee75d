//! `attt2m tokenize` / `attt2m embed-text` through their clap argument structs.

use attt2m::cli::clip::{run_embed_text, run_tokenize, EmbedTextArgs, TokenizeArgs};
use attt2m::io::weights::WeightStore;
use clap::Parser;
use std::ffi::OsString;
use std::os::unix::ffi::OsStringExt;
use std::path::{Path, PathBuf};

#[derive(Parser)]
struct Tok {
    #[command(flatten)]
    a: TokenizeArgs,
}

#[derive(Parser)]
struct Embed {
    #[command(flatten)]
    a: EmbedTextArgs,
}

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(rel)
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-clip");
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

#[test]
fn tokenize_accepts_non_utf8_and_long_text() {
    let bad = OsString::from_vec(vec![b'a', 0xff, b' ', b'm', b'a', b'n']);
    let long = OsString::from("walk ".repeat(100));
    let t = Tok::try_parse_from([OsString::from("tokenize"), "--json".into(), bad, long, "".into()]).unwrap();
    assert_eq!(t.a.texts.len(), 3);
    run_tokenize(&t.a).unwrap();
    let t = Tok::try_parse_from(["tokenize", "a person walks"]).unwrap();
    run_tokenize(&t.a).unwrap();
    assert!(Tok::try_parse_from(["tokenize"]).is_err(), "TEXT is required");
    let t = Tok::try_parse_from(["tokenize", "--tokenizer", "/nonexistent.json", "x"]).unwrap();
    assert!(run_tokenize(&t.a).unwrap_err().to_string().contains("/nonexistent.json"));
}

#[test]
fn embed_text_writes_the_goldens() {
    let texts: Vec<String> = serde_json::from_slice(&std::fs::read(fixture("official/clip_text.texts.json")).unwrap()).unwrap();
    let golden = WeightStore::open(&fixture("official/clip_text.io.safetensors")).unwrap();
    for (case, cpu) in [("clip_text", true), ("clip_text_hf", true), ("clip_text", false)] {
        let out = tmp(&format!("{case}-{cpu}.safetensors"));
        let weights = fixture(&format!("official/{case}.weights.safetensors"));
        let mut argv: Vec<OsString> = vec!["embed-text".into(), "--clip".into(), weights.into(), "--out".into(), out.clone().into()];
        if cpu {
            argv.push("--cpu".into());
        }
        argv.extend(texts.iter().map(OsString::from));
        let e = Embed::try_parse_from(argv).unwrap();
        run_embed_text(&e.a).unwrap();
        let got = WeightStore::open(&out).unwrap();
        assert_eq!(got.i32s("tokens").unwrap(), golden.i32s("tokens").unwrap(), "{case}");
        for name in ["word_features", "sentence_features"] {
            let (g, w) = (got.f32(name).unwrap(), golden.f32(name).unwrap());
            assert_eq!(g.shape, w.shape);
            let err = g.data.iter().zip(&w.data).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(err < 1e-4, "{case} {name}: {err}");
        }
        assert_eq!(got.metadata["texts"], serde_json::to_string(&texts).unwrap());
    }
    // A bad weights file is an error naming it, and leaves no output behind.
    let out = tmp("bad.safetensors");
    let e = Embed::try_parse_from(["embed-text", "--cpu", "--clip", "/nonexistent.safetensors", "--out", out.to_str().unwrap(), "x"]).unwrap();
    assert!(run_embed_text(&e.a).unwrap_err().to_string().contains("/nonexistent.safetensors"));
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
}
