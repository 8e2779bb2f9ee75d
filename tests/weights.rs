//! Weights I/O: checkpoints, safetensors, schema, convert, synth.

#[path = "common/files.rs"]
mod files;

use attt2m::io::checkpoint::load_checkpoint;
use attt2m::io::weights::WeightStore;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/official").join(name)
}

#[test]
fn pth_matches_safetensors_bit_for_bit() {
    for (pth, key, st) in [
        ("vqvae_t2m.pth", "net", "vqvae_t2m.weights.safetensors"),
        ("trans.pth", "trans", "trans.weights.safetensors"),
    ] {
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
    assert_eq!(
        (
            v.width,
            v.code_dim,
            v.nb_code,
            v.down_t,
            v.depth,
            v.stride_t,
            v.out_channels,
            v.dilation_growth_rate
        ),
        (512, 512, 512, 2, 3, 2, 263, 3)
    );
    assert_eq!(c.dataset(), Some("t2m"));
    let c2 = validate_table(Component::Transformer, &p, &tr, &none).unwrap();
    let t = c2.transformer().unwrap();
    assert_eq!(
        (
            t.embed_dim,
            t.clip_dim,
            t.num_vq,
            t.block_size,
            t.num_layers,
            t.num_layers_cross,
            t.fc_rate,
            t.n_head
        ),
        (1024, 512, 512, 51, 9, 2, 4, 16)
    );
    assert_eq!(t.num_vq + 1, 513);
    // The schema, expanded with the released config, gives exactly the listed keys and shapes.
    for (cfg, table) in [(&c, &vq), (&c2, &tr)] {
        let exp: ShapeTable = expected_keys(cfg)
            .unwrap()
            .into_iter()
            .map(|e| (e.name, (DType::F32, e.shape)))
            .collect();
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
            assert_eq!(
                (k.width, k.layers, k.vocab, k.context, k.embed_dim, k.heads),
                (64, 2, 49408, 77, 32, 2),
                "{f}"
            );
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
    s.tensors.insert(
        "trans_base.cond_emb.bias".into(),
        attt2m::io::weights::StoredTensor::from_f32(&[3], &[0.0; 3]),
    );
    let mut ids = t.clone();
    ids.dtype = DType::I32;
    s.tensors.insert("trans_head.ln_f.bias".into(), ids);
    let e = validate(Component::Transformer, &s).unwrap_err();
    let msg = e.to_string();
    match e {
        attt2m::Error::Schema { problems, .. } => assert_eq!(problems.len(), 4, "{msg}"),
        other => panic!("{other}"),
    }
    for needle in [
        "missing tensor `trans_head.blocks.1.attn.key.weight`",
        "unexpected tensor `trans_base.extra`",
        "`trans_base.cond_emb.bias`: expected shape [128], got [3]",
        "`trans_head.ln_f.bias`: dtype I32",
    ] {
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
        let clip: ShapeTable = table
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("clip.").map(|s| (s.to_string(), v.clone())))
            .collect();
        let c = validate_table(Component::ClipText, Path::new("synth"), &clip, &none)
            .unwrap()
            .clip()
            .unwrap();
        assert_eq!((c.width, c.layers, c.vocab, c.context, c.embed_dim), (512, 12, 49408, 77, 512));
        let vqt: ShapeTable = table
            .iter()
            .filter(|(k, _)| k.starts_with("vqvae."))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        assert_eq!(
            validate_table(Component::Vqvae, Path::new("synth"), &vqt, &none).unwrap().dataset(),
            Some(ds.name())
        );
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
    assert_eq!(
        store.f32("trans_base.blocks.0.attn.mask").unwrap(),
        fx.f32("trans_base.blocks.0.attn.mask").unwrap()
    );
    assert_eq!(
        store.f32("trans_base.cross_att.1.attn.mask").unwrap(),
        fx.f32("trans_base.cross_att.1.attn.mask").unwrap()
    );
    let pe = store.f32("vqvae.encoder.spatial_transformer.joint_pos_encoder.pe").unwrap();
    let fpe = WeightStore::open(&fixture("vqvae_t2m.weights.safetensors"))
        .unwrap()
        .f32("vqvae.encoder.spatial_transformer.joint_pos_encoder.pe")
        .unwrap();
    let err = pe.data.iter().zip(&fpe.data).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(err < 1e-5, "pe differs by {err}");
    assert_eq!(store.f32("clip.ln_final.weight").unwrap().data, vec![1.0; 64]);
    let w = store.f32("trans_base.blocks.0.mlp.0.weight").unwrap();
    let bound = 1.0 / 64f32.sqrt();
    assert!(
        w.data.iter().all(|v| v.abs() <= bound) && w.data.iter().any(|v| v.abs() > bound * 0.9)
    );
}

// ---------------------------------------------------------------- hostile input

use attt2m::io::checkpoint::load_checkpoint_bytes;
use attt2m::io::convert::{convert, ConvertOptions};
use std::io::{Read as _, Write as _};

/// A fresh temporary directory for one test.
fn tmpdir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("weights-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A torch-style zip: `archive/<name>` entries, stored uncompressed.
fn torch_zip(entries: &[(&str, &[u8])]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opt =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, data) in entries {
        w.start_file(format!("archive/{name}"), opt).unwrap();
        w.write_all(data).unwrap();
    }
    w.finish().unwrap().into_inner()
}

/// All entries of a zip, in order.
fn unzip(bytes: &[u8]) -> Vec<(String, Vec<u8>)> {
    let mut z = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    (0..z.len())
        .map(|i| {
            let mut f = z.by_index(i).unwrap();
            let mut v = Vec::new();
            f.read_to_end(&mut v).unwrap();
            (f.name().split_once('/').unwrap().1.to_string(), v)
        })
        .collect()
}

/// The official pth with its data.pkl passed through `edit`.
fn edited_pth(file: &str, edit: impl Fn(&[u8]) -> Vec<u8>) -> Vec<u8> {
    let entries = unzip(&std::fs::read(fixture(file)).unwrap());
    let edited: Vec<(String, Vec<u8>)> = entries
        .into_iter()
        .map(|(n, d)| {
            if n == "data.pkl" {
                let e = edit(&d);
                (n, e)
            } else {
                (n, d)
            }
        })
        .collect();
    torch_zip(&edited.iter().map(|(n, d)| (n.as_str(), d.as_slice())).collect::<Vec<_>>())
}

fn replace(hay: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < hay.len() {
        if hay[i..].starts_with(from) {
            out.extend_from_slice(to);
            i += from.len();
        } else {
            out.push(hay[i]);
            i += 1;
        }
    }
    out
}

#[test]
fn malicious_pickle_is_refused_and_nothing_is_written() {
    // GLOBAL posix.system + REDUCE: what `pickle.loads` would execute.
    let evil = torch_zip(&[
        ("data.pkl", b"\x80\x02cposix\nsystem\nX\x0e\x00\x00\x00touch /tmp/pwn\x85R."),
        ("version", b"3\n"),
    ]);
    let e =
        load_checkpoint_bytes(Path::new("evil.pth"), &evil, Some("net")).unwrap_err().to_string();
    assert!(e.contains("refusing pickle global `posix.system`") && e.contains("evil.pth"), "{e}");
    // Protocol 4 STACK_GLOBAL spelling of builtins.eval.
    let evil4 =
        torch_zip(&[("data.pkl", b"\x80\x04\x8c\x08builtins\x8c\x04eval\x93\x8c\x011\x85R.")]);
    let e = load_checkpoint_bytes(Path::new("e.pth"), &evil4, None).unwrap_err().to_string();
    assert!(e.contains("`builtins.eval`"), "{e}");
    // Through convert: refused, and no output (not even a temp file) is left behind.
    let d = tmpdir("evil");
    std::fs::write(d.join("evil.pth"), &evil).unwrap();
    let out = d.join("out.safetensors");
    let opts =
        ConvertOptions { vqvae: Some(d.join("evil.pth")), out: out.clone(), ..Default::default() };
    let e = convert(&opts).unwrap_err().to_string();
    assert!(e.contains("posix.system"), "{e}");
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1, "only the input remains");
}

#[test]
fn broken_checkpoints_give_clear_errors() {
    let pth = std::fs::read(fixture("vqvae_t2m.pth")).unwrap();
    let p = Path::new("vqvae_t2m.pth");
    // Truncated archive.
    for cut in [10, pth.len() / 2, pth.len() - 30] {
        let e = load_checkpoint_bytes(p, &pth[..cut], Some("net")).unwrap_err();
        assert!(matches!(e, attt2m::Error::Format { .. }), "{e}");
    }
    // Truncated pickle inside a valid zip.
    let z = edited_pth("vqvae_t2m.pth", |d| d[..d.len() / 3].to_vec());
    let e = load_checkpoint_bytes(p, &z, Some("net")).unwrap_err().to_string();
    assert!(e.contains("truncated"), "{e}");
    // Missing key: the error lists what is there.
    let e = load_checkpoint(&fixture("trans.pth"), Some("net")).unwrap_err().to_string();
    assert!(e.contains("no key `net`") && e.contains("`trans`"), "{e}");
    // Unsupported dtype.
    let z = edited_pth("vqvae_t2m.pth", |d| {
        replace(d, b"torch\nFloatStorage\n", b"torch\nComplexFloatStorage\n")
    });
    let e = load_checkpoint_bytes(p, &z, Some("net")).unwrap_err().to_string();
    assert!(e.contains("unsupported tensor dtype") && e.contains("ComplexFloatStorage"), "{e}");
    // Storage sizes that disagree with the pickle.
    let mut entries = unzip(&pth);
    for (n, d) in entries.iter_mut() {
        if n == "data/0" {
            d.truncate(d.len() - 4);
        }
    }
    let z = torch_zip(&entries.iter().map(|(n, d)| (n.as_str(), d.as_slice())).collect::<Vec<_>>());
    let e = load_checkpoint_bytes(p, &z, Some("net")).unwrap_err().to_string();
    assert!(e.contains("storage `0`"), "{e}");
    // Not a zip at all / legacy format.
    assert!(load_checkpoint_bytes(p, b"\x80\x02}q\x00.", None)
        .unwrap_err()
        .to_string()
        .contains("legacy"));
}

#[test]
fn strided_views_in_a_pickle_are_made_contiguous() {
    // {'w': tensor of size (3,2) stride (1,3) over a 6-element float storage} = transpose.
    let pkl = b"\x80\x02}X\x01\x00\x00\x00wctorch._utils\n_rebuild_tensor_v2\n((X\x07\x00\x00\x00storagectorch\nFloatStorage\nX\x01\x00\x00\x000X\x03\x00\x00\x00cpuK\x06tQK\x00K\x03K\x02\x86K\x01K\x03\x86\x89ccollections\nOrderedDict\n)RtRs.";
    let data: Vec<u8> = (0..6).flat_map(|i| (i as f32).to_le_bytes()).collect();
    let z = torch_zip(&[("data.pkl", pkl), ("data/0", &data)]);
    let t = load_checkpoint_bytes(Path::new("t.pth"), &z, None).unwrap();
    assert_eq!(t["w"].shape, vec![3, 2]);
    assert_eq!(t["w"].to_f32(), vec![0.0, 3.0, 1.0, 4.0, 2.0, 5.0]);
}

/// A safetensors file with a hand-written header.
fn raw_safetensors(header: &str, data_len: usize) -> Vec<u8> {
    let mut b = (header.len() as u64).to_le_bytes().to_vec();
    b.extend_from_slice(header.as_bytes());
    b.extend(std::iter::repeat_n(0u8, data_len));
    b
}

#[test]
fn lying_safetensors_headers_are_refused() {
    let p = Path::new("liar.safetensors");
    let cases = [
        (r#"{"a":{"dtype":"F32","shape":[2],"data_offsets":[0,16]}}"#, 8),
        (r#"{"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}}"#, 8),
        (r#"{"a":{"dtype":"F32","shape":[2],"data_offsets":[8,16]}}"#, 16),
        (r#"{"a":{"dtype":"F32","shape":[4611686018427387904,8],"data_offsets":[0,16]}}"#, 16),
        (r#"{"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}"#, 8),
        (r#"{"a":{"dtype":"F8_E4M3","shape":[8],"data_offsets":[0,8]}}"#, 8),
    ];
    for (h, n) in cases {
        let e = WeightStore::from_bytes(p, &raw_safetensors(h, n)).unwrap_err();
        assert!(
            matches!(e, attt2m::Error::Format { .. }) && e.to_string().contains("liar.safetensors"),
            "{h}: {e}"
        );
    }
    assert!(WeightStore::from_bytes(
        p,
        &raw_safetensors(r#"{"a":{"dtype":"F8_E4M3","shape":[8],"data_offsets":[0,8]}}"#, 8)
    )
    .unwrap_err()
    .to_string()
    .contains("unsupported dtype"));
    let mut huge = u64::MAX.to_le_bytes().to_vec();
    huge.extend_from_slice(b"{}");
    assert!(WeightStore::from_bytes(p, &huge).is_err());
}

#[test]
fn fuzz_readers_never_panic_or_hang() {
    let pkl = unzip(&std::fs::read(fixture("trans.pth")).unwrap())
        .into_iter()
        .find(|(n, _)| n == "data.pkl")
        .unwrap()
        .1;
    let small_zip = {
        let data: Vec<u8> = (0..6).flat_map(|i| (i as f32).to_le_bytes()).collect();
        let pkl = b"\x80\x02}X\x01\x00\x00\x00wctorch._utils\n_rebuild_tensor_v2\n((X\x07\x00\x00\x00storagectorch\nFloatStorage\nX\x01\x00\x00\x000X\x03\x00\x00\x00cpuK\x06tQK\x00K\x03K\x02\x86K\x01K\x03\x86\x89ccollections\nOrderedDict\n)RtRs.";
        torch_zip(&[("data.pkl", pkl), ("data/0", &data)])
    };
    let st = {
        let mut t = BTreeMap::new();
        t.insert(
            "a".to_string(),
            attt2m::io::weights::StoredTensor::from_f32(&[2, 2], &[1.0, 2.0, 3.0, 4.0]),
        );
        t.insert(
            "b".to_string(),
            attt2m::io::weights::StoredTensor::from_f16(&[3], &[1.0, 2.0, 3.0]),
        );
        attt2m::io::weights::safetensors_bytes(Path::new("m"), &t, &BTreeMap::new()).unwrap()
    };
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut rng = attt2m::Rng::new(0xF022);
        let start = std::time::Instant::now();
        let mut cases = 0usize;
        let seeds: [&[u8]; 3] = [&pkl, &small_zip, &st];
        while cases < 6000 && start.elapsed() < std::time::Duration::from_secs(8) {
            let which = cases % 3;
            let input = files::mutate(&mut rng, &[seeds[which].to_vec()]);
            let r = std::panic::catch_unwind(|| match which {
                0 => {
                    let _ = attt2m::io::pickle::unpickle(Path::new("f.pkl"), &input);
                }
                1 => {
                    let _ = load_checkpoint_bytes(Path::new("f.pth"), &input, None);
                }
                _ => {
                    let _ = WeightStore::from_bytes(Path::new("f.safetensors"), &input);
                }
            });
            if r.is_err() {
                tx.send(Err(format!(
                    "panic on case {cases} (reader {which}): {:?}",
                    &input[..input.len().min(64)]
                )))
                .unwrap();
                return;
            }
            cases += 1;
        }
        tx.send(Ok(cases)).unwrap();
    });
    match rx.recv_timeout(std::time::Duration::from_secs(60)) {
        Ok(Ok(n)) => assert!(n >= 500, "only {n} cases ran"),
        Ok(Err(m)) => panic!("{m}"),
        Err(_) => panic!("a reader hung"),
    }
}


// ---------------------------------------------------------------- convert + inspect

use attt2m::cli::inspect;
use attt2m::io::convert::FloatDType;

#[test]
fn convert_single_components_keep_official_names() {
    let d = tmpdir("single");
    // VQ-VAE from the .pth: bit-identical to the official safetensors, official names.
    let out = d.join("vq.safetensors");
    convert(&ConvertOptions {
        vqvae: Some(fixture("vqvae_t2m.pth")),
        out: out.clone(),
        ..Default::default()
    })
    .unwrap();
    let got = WeightStore::open(&out).unwrap();
    assert_eq!(
        got.tensors,
        WeightStore::open(&fixture("vqvae_t2m.weights.safetensors")).unwrap().tensors
    );
    assert_eq!(got.metadata["dilation_growth_rate"], "3");
    assert_eq!(got.metadata["dataset"], "t2m");
    assert_eq!(got.metadata["source.vqvae"], "vqvae_t2m.pth");
    assert_eq!(got.metadata["sha256.vqvae"].len(), 64);
    // HuggingFace CLIP names become OpenAI names, exactly equal to the OpenAI fixture.
    let out = d.join("clip.safetensors");
    convert(&ConvertOptions {
        clip: Some(fixture("clip_text_hf.weights.safetensors")),
        out: out.clone(),
        ..Default::default()
    })
    .unwrap();
    let got = WeightStore::open(&out).unwrap();
    assert_eq!(
        got.tensors,
        WeightStore::open(&fixture("clip_text.weights.safetensors")).unwrap().tensors
    );
    assert_eq!(got.metadata["transformer_heads"], "2");
    // inspect reads a .pth directly (state_dict picked automatically).
    let (text, v) = inspect::report(&fixture("trans.pth")).unwrap();
    v.unwrap();
    assert!(text.contains("component transformer: 116 tensors"), "{text}");
    // --dataset contradicting the VQ-VAE is refused.
    let e = convert(&ConvertOptions {
        vqvae: Some(fixture("vqvae_kit.weights.safetensors")),
        dataset: Some(Dataset::T2m),
        out: d.join("x.safetensors"),
        ..Default::default()
    });
    assert!(e.unwrap_err().to_string().contains("dataset conflict"));
}

#[test]
fn convert_bundle_inspect_and_f16() {
    let d = tmpdir("bundle");
    let hm = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/humanml3d");
    let mut opts = ConvertOptions {
        vqvae: Some(fixture("vqvae_t2m.pth")),
        transformer: Some(fixture("trans.pth")),
        mean: Some(hm.join("Mean.npy")),
        std: Some(hm.join("Std.npy")),
        out: d.join("bundle.safetensors"),
        ..Default::default()
    };
    let r = convert(&opts).unwrap();
    assert!(r.bundle);
    let b = WeightStore::open(&opts.out).unwrap();
    assert_eq!(schema::detect(&b), vec![Component::Vqvae, Component::Transformer]);
    // A .pth has no metadata: the official default, unless overridden.
    assert_eq!(b.metadata["n_head"], "16");
    opts.n_head = Some(4);
    convert(&opts).unwrap();
    let b = WeightStore::open(&opts.out).unwrap();
    assert_eq!(b.metadata["n_head"], "4");
    assert_eq!(b.metadata["dataset"], "t2m");
    assert_eq!(b.shape("mean"), Some(&[263][..]));
    let fx = WeightStore::open(&fixture("trans.weights.safetensors")).unwrap();
    assert_eq!(b.tensors["trans_head.head.weight"], fx.tensors["trans_head.head.weight"]);

    let (text, verdict) = inspect::report(&opts.out).unwrap();
    verdict.unwrap();
    for needle in [
        "bundle",
        "component vqvae",
        "component transformer",
        "nb_code=64",
        "dataset=t2m",
        "schema: OK",
        "stats mean: [263] F32",
    ] {
        assert!(text.contains(needle), "{needle} not in\n{text}");
    }

    // f16 halves the file (codebook and stats stay f32).
    let f32_len = std::fs::metadata(&opts.out).unwrap().len();
    opts.dtype = FloatDType::F16;
    opts.out = d.join("bundle16.safetensors");
    convert(&opts).unwrap();
    let f16_len = std::fs::metadata(&opts.out).unwrap().len();
    assert!((f16_len as f64) < 0.52 * f32_len as f64, "{f16_len} vs {f32_len}");
    let b16 = WeightStore::open(&opts.out).unwrap();
    assert_eq!(b16.tensors["vqvae.quantizer.codebook"].dtype, DType::F32);
    assert_eq!(b16.tensors["mean"].dtype, DType::F32);
    assert_eq!(b16.tensors["trans_base.tok_emb.weight"].dtype, DType::F16);
    inspect::report(&opts.out).unwrap().1.unwrap();

    // A CLIP whose width does not match the transformer's clip_dim is refused, nothing written.
    opts.clip = Some(fixture("clip_text.weights.safetensors"));
    opts.out = d.join("bad.safetensors");
    let e = convert(&opts).unwrap_err().to_string();
    assert!(e.contains("clip_dim = 512 but clip_text width = 64"), "{e}");
    assert!(!opts.out.exists());

    // inspect fails on an invalid file.
    let mut broken = WeightStore::open(&fixture("vqvae_t2m.weights.safetensors")).unwrap();
    broken.tensors.remove("vqvae.quantizer.codebook");
    let p = d.join("broken.safetensors");
    attt2m::io::weights::write_safetensors(&p, &broken.tensors, &broken.metadata).unwrap();
    let (text, verdict) = inspect::report(&p).unwrap();
    assert!(verdict.is_err() && text.contains("INVALID"), "{text}");
}

#[test]
fn synth_small_file_round_trips() {
    let d = tmpdir("synth");
    let out = d.join("s.safetensors");
    attt2m::cli::synth::run(&attt2m::cli::synth::SynthArgs {
        dataset: Dataset::T2m,
        seed: 3,
        small: true,
        dtype: FloatDType::F16,
        evaluator: false,
        out: out.clone(),
    })
    .unwrap();
    let s = WeightStore::open(&out).unwrap();
    assert_eq!(s.metadata["synthetic"], "true");
    assert_eq!(schema::validate_all(&s).unwrap().len(), 3);
    let (text, v) = inspect::report(&out).unwrap();
    v.unwrap();
    assert!(text.contains("component clip_text") && text.contains("F16"), "{text}");
}

/// Generates the full released-size bundle (~1.3 GB in memory, a few seconds in release) and
/// validates it against the schema.
#[test]
fn synth_full_size_bundle_in_memory() {
    let t0 = std::time::Instant::now();
    let (t, m) = synth_bundle(Dataset::T2m, 1, false);
    let store = WeightStore::from_parts("synth-full", t, m);
    let cfgs = schema::validate_all(&store).unwrap();
    assert_eq!(cfgs[&Component::Transformer].transformer().unwrap().embed_dim, 1024);
    eprintln!("full synth: {} tensors, {:.2} GB, {:?}", store.tensors.len(), store.nbytes() as f64 / 1e9, t0.elapsed());
}
