//! Weights I/O: checkpoints, safetensors, schema, convert, synth.

use attt2m::io::checkpoint::load_checkpoint;
use attt2m::io::weights::WeightStore;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/official").join(name)
}

#[test]
fn pth_matches_safetensors_bit_for_bit() {
    for (pth, key, st) in [("vqvae_t2m.pth", "net", "vqvae_t2m.weights.safetensors"), ("trans.pth", "trans", "trans.weights.safetensors")] {
        let got = load_checkpoint(&fixture(pth), Some(key)).unwrap();
        let want = WeightStore::open(&fixture(st)).unwrap();
        assert_eq!(got.len(), want.tensors.len(), "{pth}");
        for (k, w) in &want.tensors {
            let g = got.get(k).unwrap_or_else(|| panic!("{pth}: missing {k}"));
            assert_eq!(g, w, "{pth}: tensor {k} differs");
        }
    }
}

// ---------------------------------------------------------------- schema

use attt2m::io::schema::{self, expected_keys, validate, validate_table, Component, ShapeTable};
use attt2m::io::weights::DType;
use std::collections::BTreeMap;

/// Parses `state_dict_keys.txt`: sections `## VQ-VAE` / `## Transformer`, lines `key (d, ...) dtype`.
fn released_keys() -> (ShapeTable, ShapeTable) {
    let text = std::fs::read_to_string(fixture("state_dict_keys.txt")).unwrap();
    let (mut vq, mut tr) = (ShapeTable::new(), ShapeTable::new());
    let mut section = 0;
    for line in text.lines() {
        if line.starts_with("## VQ-VAE") {
            section = 1;
        } else if line.starts_with("## Transformer") {
            section = 2;
        } else if line.starts_with('#') || line.trim().is_empty() {
            continue;
        } else {
            let (key, rest) = line.split_once(' ').unwrap();
            let dims = rest[rest.find('(').unwrap() + 1..rest.find(')').unwrap()]
                .split(',')
                .filter(|s| !s.trim().is_empty())
                .map(|s| s.trim().parse().unwrap())
                .collect();
            assert!(rest.ends_with("torch.float32"), "{line}");
            let t = if section == 1 { &mut vq } else { &mut tr };
            t.insert(key.to_string(), (DType::F32, dims));
        }
    }
    (vq, tr)
}

#[test]
fn schema_matches_released_key_listing() {
    let (vq, tr) = released_keys();
    assert_eq!((vq.len(), tr.len()), (103, 354));
    let none = BTreeMap::new();
    let p = fixture("state_dict_keys.txt");
    let c = validate_table(Component::Vqvae, &p, &vq, &none).unwrap();
    let v = c.vqvae().unwrap();
    assert_eq!((v.width, v.code_dim, v.nb_code, v.down_t, v.depth, v.stride_t, v.out_channels, v.dilation_growth_rate), (512, 512, 512, 2, 3, 2, 263, 3));
    assert_eq!(c.dataset(), Some("t2m"));
    let c2 = validate_table(Component::Transformer, &p, &tr, &none).unwrap();
    let t = c2.transformer().unwrap();
    assert_eq!((t.embed_dim, t.clip_dim, t.num_vq, t.block_size, t.num_layers, t.num_layers_cross, t.fc_rate, t.n_head), (1024, 512, 512, 51, 9, 2, 4, 16));
    assert_eq!(t.num_vq + 1, 513);
    // The schema, expanded with the released config, gives exactly the listed keys and shapes.
    for (cfg, table) in [(&c, &vq), (&c2, &tr)] {
        let exp: ShapeTable = expected_keys(cfg).unwrap().into_iter().map(|e| (e.name, (DType::F32, e.shape))).collect();
        assert_eq!(&exp, table);
    }
    // KIT differs only in the last decoder conv.
    let mut kit = vq.clone();
    kit.insert("vqvae.decoder.model.6.weight".into(), (DType::F32, vec![251, 512, 3]));
    kit.insert("vqvae.decoder.model.6.bias".into(), (DType::F32, vec![251]));
    assert_eq!(validate_table(Component::Vqvae, &p, &kit, &none).unwrap().dataset(), Some("kit"));
}

#[test]
fn schema_accepts_every_fixture() {
    let cases = [
        ("vqvae_t2m.weights.safetensors", Component::Vqvae),
        ("vqvae_kit.weights.safetensors", Component::Vqvae),
        ("trans.weights.safetensors", Component::Transformer),
        ("clip_text.weights.safetensors", Component::ClipText),
        ("clip_text_hf.weights.safetensors", Component::ClipText),
    ];
    for (f, comp) in cases {
        let s = WeightStore::open(&fixture(f)).unwrap();
        assert_eq!(schema::detect(&s), vec![comp], "{f}");
        let c = validate(comp, &s).unwrap_or_else(|e| panic!("{f}: {e}"));
        // Shape-inferred symbols agree with the metadata the fixtures were generated with.
        fn meta_name(comp: Component, sym: &str) -> &str {
            match (comp, sym) {
            (Component::Vqvae, "dataset") => "dataname",
            (Component::ClipText, "width") => "transformer_width",
            (Component::ClipText, "layers") => "transformer_layers",
            (Component::ClipText, "vocab") => "vocab_size",
            (Component::ClipText, "context") => "context_length",
            (_, s) => s,
            }
        }
        for (sym, v) in &c.symbols {
            if let Some(m) = s.metadata.get(meta_name(comp, sym)) {
                assert_eq!(m, &v.to_string(), "{f}: {sym}");
            }
        }
        if comp == Component::Vqvae {
            assert_eq!(c.dataset().unwrap(), s.metadata["dataname"], "{f}");
        }
        if comp == Component::ClipText {
            let k = c.clip().unwrap();
            assert_eq!((k.width, k.layers, k.vocab, k.context, k.embed_dim, k.heads), (64, 2, 49408, 77, 32, 2), "{f}");
        }
    }
}

#[test]
fn schema_reports_all_problems_at_once() {
    let mut s = WeightStore::open(&fixture("trans.weights.safetensors")).unwrap();
    s.tensors.remove("trans_head.blocks.1.attn.key.weight");
    s.tensors.remove("trans_base.blocks.0.attn.mask"); // optional: no problem
    let t = s.tensors["trans_base.word_emb.bias"].clone();
    s.tensors.insert("trans_base.extra".into(), t.clone());
    s.tensors.insert("trans_base.cond_emb.bias".into(), attt2m::io::weights::StoredTensor::from_f32(&[3], &[0.0; 3]));
    let mut ids = t.clone();
    ids.dtype = DType::I32;
    s.tensors.insert("trans_head.ln_f.bias".into(), ids);
    let e = validate(Component::Transformer, &s).unwrap_err();
    let msg = e.to_string();
    match e {
        attt2m::Error::Schema { problems, .. } => assert_eq!(problems.len(), 4, "{msg}"),
        other => panic!("{other}"),
    }
    for needle in ["missing tensor `trans_head.blocks.1.attn.key.weight`", "unexpected tensor `trans_base.extra`", "`trans_base.cond_emb.bias`: expected shape [128], got [3]", "`trans_head.ln_f.bias`: dtype I32"] {
        assert!(msg.contains(needle), "{needle} not in {msg}");
    }
    // Vision-tower keys next to a CLIP text tower are ignored, not unexpected.
    let mut c = WeightStore::open(&fixture("clip_text.weights.safetensors")).unwrap();
    let any = c.tensors["ln_final.bias"].clone();
    for k in ["visual.conv1.weight", "logit_scale"] {
        c.tensors.insert(k.into(), any.clone());
    }
    validate(Component::ClipText, &c).unwrap();
}

// ---------------------------------------------------------------- synth

use attt2m::io::bundle::Dataset;
use attt2m::io::synth::{synth_bundle, synth_shapes};

#[test]
fn synth_full_size_layout_validates() {
    for ds in [Dataset::T2m, Dataset::Kit] {
        let table = synth_shapes(ds, false);
        let (vq, tr) = released_keys();
        // The VQ-VAE and transformer parts are exactly the released listing (t2m).
        if ds == Dataset::T2m {
            for (k, v) in vq.iter().chain(tr.iter()) {
                assert_eq!(table.get(k), Some(v), "{k}");
            }
        }
        // Validate each part via a data-less store view.
        let none = BTreeMap::new();
        let clip: ShapeTable = table.iter().filter_map(|(k, v)| k.strip_prefix("clip.").map(|s| (s.to_string(), v.clone()))).collect();
        let c = validate_table(Component::ClipText, Path::new("synth"), &clip, &none).unwrap().clip().unwrap();
        assert_eq!((c.width, c.layers, c.vocab, c.context, c.embed_dim), (512, 12, 49408, 77, 512));
        let vqt: ShapeTable = table.iter().filter(|(k, _)| k.starts_with("vqvae.")).map(|(k, v)| (k.clone(), v.clone())).collect();
        assert_eq!(validate_table(Component::Vqvae, Path::new("synth"), &vqt, &none).unwrap().dataset(), Some(ds.name()));
    }
}

#[test]
fn synth_small_bundle_validates_and_is_seeded() {
    let (t, m) = synth_bundle(Dataset::Kit, 7, true);
    let store = WeightStore::from_parts("synth", t.clone(), m.clone());
    let cfgs = schema::validate_all(&store).unwrap();
    assert_eq!(cfgs.len(), 3);
    assert_eq!(cfgs[&Component::Vqvae].dataset(), Some("kit"));
    assert_eq!(m["synthetic"], "true");
    let (t2, _) = synth_bundle(Dataset::Kit, 7, true);
    assert_eq!(t, t2);
    let (t3, _) = synth_bundle(Dataset::Kit, 8, true);
    assert_ne!(t["vqvae.quantizer.codebook"], t3["vqvae.quantizer.codebook"]);
    // Buffers are computed, not random: they equal the official fixture's.
    let fx = WeightStore::open(&fixture("trans.weights.safetensors")).unwrap();
    assert_eq!(store.f32("trans_base.blocks.0.attn.mask").unwrap(), fx.f32("trans_base.blocks.0.attn.mask").unwrap());
    assert_eq!(store.f32("trans_base.cross_att.1.attn.mask").unwrap(), fx.f32("trans_base.cross_att.1.attn.mask").unwrap());
    let pe = store.f32("vqvae.encoder.spatial_transformer.joint_pos_encoder.pe").unwrap();
    let fpe = WeightStore::open(&fixture("vqvae_t2m.weights.safetensors")).unwrap().f32("vqvae.encoder.spatial_transformer.joint_pos_encoder.pe").unwrap();
    let err = pe.data.iter().zip(&fpe.data).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(err < 1e-5, "pe differs by {err}");
    assert_eq!(store.f32("clip.ln_final.weight").unwrap().data, vec![1.0; 64]);
    let w = store.f32("trans_base.blocks.0.mlp.0.weight").unwrap();
    let bound = 1.0 / 64f32.sqrt();
    assert!(w.data.iter().all(|v| v.abs() <= bound) && w.data.iter().any(|v| v.abs() > bound * 0.9));
}
