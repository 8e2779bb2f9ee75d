//! CLIP tokenizer and text tower against OpenAI's `clip.tokenize` ids and the official goldens
//! (OpenAI and HuggingFace naming), on the CPU reference and on the GPU.

#[path = "ops/harness.rs"]
mod harness;

use attt2m::backend::{Backend, CpuBackend};
use attt2m::gpu::WeightDType;
use attt2m::io::tokenizer::{ClipTokenizer, CONTEXT, EOT, SOT};
use attt2m::io::weights::{StoredTensor, WeightStore};
use attt2m::model::clip::{synthetic_weights, ClipText, ClipTextConfig};
use attt2m::Tensor;
use harness::{assert_close, cpu, gpu_backend, lock, max_abs};
use std::path::{Path, PathBuf};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(rel)
}

fn tokenizer() -> ClipTokenizer {
    ClipTokenizer::embedded().expect("embedded tokenizer")
}

#[derive(serde::Deserialize)]
struct Case {
    text: String,
    ids: Vec<u32>,
}

#[test]
fn token_ids_match_openai_clip_tokenize() {
    let cases: Vec<Case> = serde_json::from_slice(&std::fs::read(fixture("tokenizer/token_ids.json")).unwrap()).unwrap();
    assert!(cases.len() >= 10);
    let tok = tokenizer();
    for c in &cases {
        let (ids, truncated) = tok.encode(&c.text).unwrap();
        assert_eq!(ids, c.ids, "{:?}", c.text);
        assert!(!truncated, "{:?}", c.text);
    }
}

#[test]
fn tokenizer_from_file_matches_embedded() {
    let file = ClipTokenizer::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clip_tokenizer.json")).unwrap();
    let text = "A person walks forward, then turns around!";
    assert_eq!(file.encode(text).unwrap(), tokenizer().encode(text).unwrap());
    let e = ClipTokenizer::from_file(Path::new("/nonexistent/tokenizer.json")).err().unwrap().to_string();
    assert!(e.contains("/nonexistent/tokenizer.json"), "{e}");
}

#[test]
fn empty_text_is_sot_eot() {
    let (ids, truncated) = tokenizer().encode("").unwrap();
    assert_eq!(&ids[..3], &[SOT, EOT, 0]);
    assert_eq!(ids.len(), CONTEXT);
    assert!(!truncated);
}

#[test]
fn long_text_is_cut_to_77_with_eot_last() {
    let tok = tokenizer();
    let long = "the person walks forward and then jumps over a box ".repeat(20);
    let (ids, truncated) = tok.encode(&long).unwrap();
    assert!(truncated);
    assert_eq!(ids.len(), CONTEXT);
    assert_eq!(ids[0], SOT);
    assert_eq!(ids[CONTEXT - 1], EOT);
    assert!(ids[1..CONTEXT - 1].iter().all(|&i| i != 0 && i != EOT));
    // The kept ids are the full encoding's prefix.
    let (short, _) = tok.encode(&long[..200]).unwrap();
    let n = short.iter().position(|&i| i == EOT).unwrap();
    assert_eq!(&ids[..n - 1], &short[..n - 1]);
    // Exactly 75 word tokens fit without truncation.
    let (ids75, t75) = tok.encode(&"jump ".repeat(75)).unwrap();
    assert!(!t75);
    assert_eq!(ids75[CONTEXT - 1], EOT);
    assert!(tok.encode(&"jump ".repeat(76)).unwrap().1);
}

#[test]
fn control_characters_and_huge_text_do_not_panic() {
    let tok = tokenizer();
    let bad = [0xffu8, 0xfe, b'a', 0x80, b' ', b'w', b'a', b'l', b'k'];
    let lossy = String::from_utf8_lossy(&bad).into_owned();
    for text in ["\0\u{1}\u{7f}\u{1b}[31m", "\t\n\r  ", "\u{202e}\u{200b}\u{feff}", "🕺💃 dance", "<|endoftext|> x", &lossy] {
        let (ids, _) = tok.encode(text).unwrap();
        assert_eq!(ids.len(), CONTEXT, "{text:?}");
        assert_eq!(ids[0], SOT);
        assert!(ids.contains(&EOT));
        let _ = tok.token_strings(&ids);
    }
    let t0 = std::time::Instant::now();
    let (ids, truncated) = tok.encode(&"x".repeat(200_000)).unwrap();
    assert!(truncated && ids[CONTEXT - 1] == EOT);
    let (_, truncated) = tok.encode(&"a, b; ".repeat(50_000)).unwrap();
    assert!(truncated);
    assert!(t0.elapsed().as_secs() < 30, "huge texts took {:?}", t0.elapsed());
}

#[test]
fn token_strings_are_readable_labels() {
    let tok = tokenizer();
    let (ids, _) = tok.encode("A person's café!").unwrap();
    let labels = tok.token_strings(&ids);
    assert_eq!(labels.len(), CONTEXT);
    let words: Vec<&str> = labels.iter().map(|s| s.as_str()).take_while(|s| !s.is_empty()).collect();
    assert_eq!(words.first(), Some(&"<sot>"));
    assert_eq!(words.last(), Some(&"<eot>"));
    assert_eq!(words[1..words.len() - 1].concat(), "aperson'scafé!");
}

struct Golden {
    tokens: Vec<Vec<u32>>,
    word: Tensor,
    sentence: Tensor,
}

fn golden(case: &str) -> Golden {
    let io = WeightStore::open(&fixture(&format!("official/{case}.io.safetensors"))).unwrap();
    let (shape, ids) = io.i32s("tokens").unwrap();
    let tokens = ids.chunks(shape[1]).map(|r| r.iter().map(|&i| i as u32).collect()).collect();
    Golden { tokens, word: io.f32("word_features").unwrap(), sentence: io.f32("sentence_features").unwrap() }
}

fn weights(case: &str) -> WeightStore {
    WeightStore::open(&fixture(&format!("official/{case}.weights.safetensors"))).unwrap()
}

#[test]
fn tokenizing_fixture_texts_reproduces_tokens() {
    let texts: Vec<String> = serde_json::from_slice(&std::fs::read(fixture("official/clip_text.texts.json")).unwrap()).unwrap();
    let g = golden("clip_text");
    assert_eq!(texts.len(), g.tokens.len());
    let tok = tokenizer();
    for (t, want) in texts.iter().zip(&g.tokens) {
        assert_eq!(&tok.encode(t).unwrap().0, want, "{t:?}");
    }
    assert_eq!(golden("clip_text_hf").tokens, g.tokens);
}

/// Embeds the golden tokens and returns the largest errors (word, sentence).
fn check_case<B: Backend>(b: &mut B, case: &str, store: &WeightStore, atol: f32) -> (f32, f32) {
    let g = golden(case);
    let model = ClipText::load(b, store).unwrap();
    assert_eq!(model.config.heads, 2);
    let (word, sentence) = model.embed(b, &g.tokens).unwrap();
    assert_close(&format!("{case} word_features"), &word, &g.word, atol, 0.0);
    assert_close(&format!("{case} sentence_features"), &sentence, &g.sentence, atol, 0.0);
    (max_abs(&word, &g.word), max_abs(&sentence, &g.sentence))
}

#[test]
fn cpu_reference_matches_goldens_both_namings() {
    for case in ["clip_text", "clip_text_hf"] {
        let e = check_case(&mut cpu(), case, &weights(case), 1e-4);
        eprintln!("{case} cpu: max |err| word {:.2e} sentence {:.2e}", e.0, e.1);
    }
}

#[test]
fn gpu_matches_goldens_both_namings_f32_and_f16() {
    let _g = lock();
    for case in ["clip_text", "clip_text_hf"] {
        let e = check_case(&mut gpu_backend(WeightDType::F32), case, &weights(case), 1e-4);
        eprintln!("{case} gpu f32: max |err| word {:.2e} sentence {:.2e}", e.0, e.1);
        // The fixture's weights are f16 values already, so f16 storage is exact: same tolerance.
        let e = check_case(&mut gpu_backend(WeightDType::F16), case, &weights(case), 1e-4);
        eprintln!("{case} gpu f16: max |err| word {:.2e} sentence {:.2e}", e.0, e.1);
    }
}

/// `store` under `prefix`, plus vision-tower tensors that must be ignored.
fn bundled(store: &WeightStore, prefix: &str) -> WeightStore {
    let mut t: std::collections::BTreeMap<String, StoredTensor> =
        store.tensors.iter().map(|(k, v)| (format!("{prefix}{k}"), v.clone())).collect();
    t.insert(format!("{prefix}visual.conv1.weight"), StoredTensor::from_f32(&[2, 3, 1], &[0.0; 6]));
    t.insert(format!("{prefix}vision_model.embeddings.class_embedding"), StoredTensor::from_f32(&[5], &[0.0; 5]));
    t.insert("trans.head.weight".into(), StoredTensor::from_f32(&[1, 1], &[0.0]));
    WeightStore::from_parts(store.path.clone(), t, store.metadata.clone())
}

#[test]
fn bundle_prefix_and_vision_tower_are_handled() {
    let _g = lock();
    for case in ["clip_text", "clip_text_hf"] {
        check_case(&mut cpu(), case, &bundled(&weights(case), "clip."), 1e-4);
        let mut plain = gpu_backend(WeightDType::F32);
        ClipText::load(&mut plain, &weights(case)).unwrap();
        let mut with_vision = gpu_backend(WeightDType::F32);
        ClipText::load(&mut with_vision, &bundled(&weights(case), "")).unwrap();
        assert_eq!(plain.persistent_bytes, with_vision.persistent_bytes, "{case}: vision tensors were uploaded");
    }
}

fn load_err(store: &WeightStore) -> String {
    match ClipText::load(&mut CpuBackend::new(), store) {
        Ok(_) => panic!("loading succeeded"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_weights_name_the_tensor_and_shape() {
    let mut s = weights("clip_text");
    s.tensors.remove("transformer.resblocks.1.mlp.c_proj.weight");
    let e = load_err(&s);
    assert!(e.contains("transformer.resblocks.1.mlp.c_proj.weight") && e.contains("[64, 256]"), "{e}");

    let mut s = weights("clip_text");
    s.tensors.insert("transformer.resblocks.0.attn.in_proj_weight".into(), StoredTensor::from_f32(&[64, 64], &[0.0; 4096]));
    let e = load_err(&s);
    assert!(e.contains("transformer.resblocks.0.attn.in_proj_weight") && e.contains("[192, 64]") && e.contains("[64, 64]"), "{e}");

    let mut s = weights("clip_text_hf");
    s.tensors.remove("text_model.encoder.layers.0.self_attn.k_proj.bias");
    let e = load_err(&s);
    assert!(e.contains("text_model.encoder.layers.0.self_attn.k_proj.bias") && e.contains("[64]"), "{e}");

    let e = load_err(&WeightStore::from_parts("empty.safetensors", Default::default(), Default::default()));
    assert!(e.contains("token_embedding.weight") && e.contains("empty.safetensors"), "{e}");

    let mut s = weights("clip_text");
    s.metadata.insert("transformer_heads".into(), "3".into());
    assert!(load_err(&s).contains("heads"));
}

#[test]
fn bad_token_rows_are_errors() {
    let mut b = cpu();
    let model = ClipText::load(&mut b, &weights("clip_text")).unwrap();
    let none: [Vec<u32>; 0] = [];
    assert!(model.embed(&mut b, &none).is_err());
    assert!(model.embed(&mut b, &[vec![SOT, EOT]]).unwrap_err().to_string().contains("77"));
    let mut row = vec![0u32; CONTEXT];
    row[0] = 49408;
    assert!(model.embed(&mut b, &[row]).unwrap_err().to_string().contains("49408"));
}

#[test]
fn f16_storage_of_f32_weights_stays_close() {
    let _g = lock();
    let c = ClipTextConfig { vocab: 1000, context: 77, width: 128, layers: 2, heads: 2, mlp_width: 512, embed_dim: 96 };
    let store = synthetic_weights(&c, 3, false);
    let tokens = [tokenizer().encode("jump").unwrap().0.iter().map(|&i| i.min(999)).collect::<Vec<u32>>()];
    let mut cb = cpu();
    let (word, sentence) = ClipText::load(&mut cb, &store).unwrap().embed(&mut cb, &tokens).unwrap();
    let mut gb = gpu_backend(WeightDType::F16);
    let (gw, gs) = ClipText::load(&mut gb, &store).unwrap().embed(&mut gb, &tokens).unwrap();
    eprintln!("f16 storage: max |err| word {:.2e} sentence {:.2e}", max_abs(&gw, &word), max_abs(&gs, &sentence));
    // f16 rounds each weight by up to 2^-11 relative; features are O(1).
    assert_close("f16 word_features", &gw, &word, 1e-2, 1e-2);
    assert_close("f16 sentence_features", &gs, &sentence, 1e-2, 1e-2);
}

#[test]
fn full_size_vit_b32_gpu_matches_cpu_reference() {
    let _g = lock();
    let c = ClipTextConfig::VIT_B_32;
    let store = synthetic_weights(&c, 7, false);
    let (tokens, _) = tokenizer().encode("a person walks forward and then turns around.").unwrap();
    let tokens = [tokens];
    let t0 = std::time::Instant::now();
    let mut cb = cpu();
    let model = ClipText::load(&mut cb, &store).unwrap();
    assert_eq!(model.config, c);
    let (word, sentence) = model.embed(&mut cb, &tokens).unwrap();
    let t_cpu = t0.elapsed();
    assert_eq!(word.shape, vec![1, 77, 512]);
    assert_eq!(sentence.shape, vec![1, 512]);

    let t0 = std::time::Instant::now();
    let mut gb = gpu_backend(WeightDType::F32);
    let gm = ClipText::load(&mut gb, &store).unwrap();
    let (gw, gs) = gm.embed(&mut gb, &tokens).unwrap();
    let t_gpu = t0.elapsed();
    eprintln!(
        "full size: cpu {t_cpu:?}, gpu f32 (load + pass) {t_gpu:?}; max |err| word {:.2e} sentence {:.2e}",
        max_abs(&gw, &word),
        max_abs(&gs, &sentence)
    );
    assert_close("full word_features", &gw, &word, 2e-4, 1e-4);
    assert_close("full sentence_features", &gs, &sentence, 2e-4, 1e-4);
}
