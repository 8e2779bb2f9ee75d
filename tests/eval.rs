//! The evaluation against the official code: the T2M evaluator on the engine vs the official
//! `get_co_embeddings` (tests/fixtures/evaluator), the metrics vs the official functions' results,
//! the GloVe files and the test split reader on the mini split, and `attt2m eval` end to end on
//! the mini split with a small synthetic bundle.
//! Tolerances: embeddings `|got - ref| <= 1e-4 (1 + max|ref|)`, FID 1e-4 relative, R-precision
//! counts exact.

use attt2m::backend::{Backend, CpuBackend, GpuBackend};
use attt2m::eval::dataset::{sample, SplitRules, TestSplit};
use attt2m::eval::metrics;
use attt2m::eval::words::{pos_index, WordVectorizer};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::io::evaluator::load_evaluator;
use attt2m::io::glove::Glove;
use attt2m::io::npy::read_npy_f64;
use attt2m::io::weights::WeightStore;
use attt2m::model::evaluator::{CoInputs, Evaluator};
use attt2m::{Rng, Tensor};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex, OnceLock};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(rel)
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval");
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

/// Runs the binary, failing with its output unless it succeeds.
fn run_ok(c: &mut Command) -> String {
    let out = c.output().unwrap();
    let (so, se) = (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{c:?} failed:\nstdout: {so}\nstderr: {se}");
    so
}

/// GPU tests of this binary run one at a time on one device.
static GPU: OnceLock<Arc<Gpu>> = OnceLock::new();
static LOCK: Mutex<()> = Mutex::new(());

fn gpu() -> GpuBackend {
    let g = GPU.get_or_init(|| Arc::new(Gpu::new(None).unwrap_or_else(|e| panic!("{e}")))).clone();
    GpuBackend::new(g, WeightDType::F32)
}

struct Io {
    store: WeightStore,
}

impl Io {
    fn open() -> Io {
        Io { store: WeightStore::open(&fixture("evaluator/evaluator_dev.io.safetensors")).unwrap() }
    }
    fn t(&self, name: &str) -> Tensor {
        self.store.f32(name).unwrap()
    }
    fn lens(&self, name: &str) -> Vec<usize> {
        self.store.i32s(name).unwrap().1.into_iter().map(|v| v as usize).collect()
    }
}

/// max |got - want| and the bound 1e-4 (1 + max |want|).
fn embedding_error(got: &Tensor, want: &Tensor) -> (f32, f32) {
    assert_eq!(got.shape, want.shape);
    let err = got.data.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    let bound = 1e-4 * (1.0 + want.data.iter().fold(0.0f32, |m, v| m.max(v.abs())));
    (err, bound)
}

fn co_embeddings<B: Backend>(b: &mut B, io: &Io) -> (Tensor, Tensor, Tensor) {
    let e = Evaluator::load(b, &load_evaluator(&fixture("evaluator/evaluator_dev.finest.tar")).unwrap()).unwrap();
    let (we, po, mo) = (io.t("word_embs"), io.t("pos_ohot"), io.t("motions"));
    let (cl, ml) = (io.lens("cap_lens"), io.lens("m_lens"));
    let x = CoInputs { word_embs: &we, pos_ohot: &po, cap_lens: &cl, motions: &mo, m_lens: &ml };
    let (text, motion) = e.co_embeddings(b, &x).unwrap();
    let movements = e.movements(b, &mo, &ml).unwrap();
    (text, motion, movements)
}

#[test]
fn evaluator_matches_the_official_embeddings_on_gpu_and_cpu() {
    let io = Io::open();
    let cfg = {
        let e = Evaluator::load(&mut CpuBackend::new(), &load_evaluator(&fixture("evaluator/evaluator_dev.finest.tar")).unwrap()).unwrap();
        e.config
    };
    assert_eq!((cfg.channels, cfg.movement, cfg.word, cfg.pos, cfg.embedding), (263, 32, 300, 15, 32), "sizes read from the shapes");
    let want = [io.t("text_embedding"), io.t("motion_embedding"), io.t("movements")];
    let got_cpu = co_embeddings(&mut CpuBackend::new(), &io);
    let got_gpu = {
        let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
        co_embeddings(&mut gpu(), &io)
    };
    for (dev, got) in [("cpu", got_cpu), ("gpu", got_gpu)] {
        for (name, g, w) in [("text_embedding", &got.0, &want[0]), ("motion_embedding", &got.1, &want[1]), ("movements", &got.2, &want[2])] {
            let (err, bound) = embedding_error(g, w);
            eprintln!("{dev} {name}: max |err| {err:.3e} (bound {bound:.3e})");
            assert!(err <= bound, "{dev} {name}: max |err| {err} > {bound}");
        }
    }
}

/// `finest.tar` with an optimizer state beside the encoders, as the released checkpoint has
/// (`torch.save` of `{..., 'text_enc_opt': optimizer.state_dict(), 'epoch': n}`).
fn finest_with_optimizer_state() -> PathBuf {
    use std::io::{Read, Write};
    let src = std::fs::read(fixture("evaluator/evaluator_dev.finest.tar")).unwrap();
    let mut z = zip::ZipArchive::new(std::io::Cursor::new(src)).unwrap();
    let tensor: &[u8] = b"ctorch._utils\n_rebuild_tensor_v2\n((X\x07\x00\x00\x00storagectorch\nFloatStorage\nX\x01\x00\x00\x000X\x03\x00\x00\x00cpuK\x20tQK\x00K\x20\x85K\x01\x85\x89ccollections\nOrderedDict\n)RtR";
    let mut opt = b"X\x0c\x00\x00\x00text_enc_opt}(X\x05\x00\x00\x00state}(K\x00}(X\x04\x00\x00\x00stepK\x03X\x07\x00\x00\x00exp_avg".to_vec();
    opt.extend_from_slice(tensor);
    opt.extend_from_slice(b"uuX\x0c\x00\x00\x00param_groups](}(X\x02\x00\x00\x00lrG");
    opt.extend_from_slice(&1e-4f64.to_be_bytes());
    opt.extend_from_slice(b"X\x05\x00\x00\x00betasG");
    opt.extend_from_slice(&0.9f64.to_be_bytes());
    opt.push(b'G');
    opt.extend_from_slice(&0.999f64.to_be_bytes());
    opt.extend_from_slice(b"\x86X\x07\x00\x00\x00amsgrad\x89X\x0c\x00\x00\x00weight_decayK\x00X\x06\x00\x00\x00params](K\x00K\x01eueu");
    let out = tmp("finest-with-optimizer.tar");
    let mut w = zip::ZipWriter::new(std::fs::File::create(&out).unwrap());
    let stored = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for i in 0..z.len() {
        let mut f = z.by_index(i).unwrap();
        let name = f.name().to_string();
        let mut data = Vec::new();
        f.read_to_end(&mut data).unwrap();
        if name.ends_with("/data.pkl") {
            assert!(data.ends_with(b"u."), "the root dict's SETITEMS closes the pickle");
            data.truncate(data.len() - 2);
            data.extend_from_slice(&opt);
            data.extend_from_slice(b"u.");
        }
        w.start_file(name, stored).unwrap();
        w.write_all(&data).unwrap();
    }
    w.finish().unwrap();
    out
}

#[test]
fn finest_tar_with_optimizer_states_loads_the_same_encoders() {
    let plain = load_evaluator(&fixture("evaluator/evaluator_dev.finest.tar")).unwrap();
    let with_opt = load_evaluator(&finest_with_optimizer_state()).unwrap();
    assert_eq!(plain.tensors.len(), with_opt.tensors.len());
    for (k, t) in &plain.tensors {
        assert_eq!(with_opt.get(k).unwrap().to_f32(), t.to_f32(), "{k}");
    }
    assert!(plain.tensors.keys().all(|k| ["movement_encoder.", "text_encoder.", "motion_encoder."].iter().any(|p| k.starts_with(p))));
}

#[test]
fn synthetic_evaluator_has_the_official_names_and_shapes() {
    use attt2m::io::evaluator::{synthetic_evaluator, EvaluatorSizes};
    let official = load_evaluator(&fixture("evaluator/evaluator_dev.finest.tar")).unwrap();
    let synth = synthetic_evaluator(EvaluatorSizes::small(263), 1);
    let shapes = |s: &WeightStore| s.tensors.iter().map(|(k, t)| (k.clone(), t.shape.clone())).collect::<Vec<_>>();
    assert_eq!(shapes(&synth), shapes(&official));
    let full = synthetic_evaluator(EvaluatorSizes::released(263), 1);
    let e = Evaluator::load(&mut CpuBackend::new(), &full).unwrap();
    assert_eq!((e.config.channels, e.config.movement, e.config.embedding), (263, 512, 512));
}

#[test]
fn eval_embed_command_writes_the_official_embeddings() {
    let out = tmp("embed.safetensors");
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    run_ok(bin().args(["eval-embed", "--evaluator"]).arg(fixture("evaluator/evaluator_dev.finest.tar")).arg("--inputs").arg(fixture("evaluator/evaluator_dev.io.safetensors")).arg("--out").arg(&out));
    let got = WeightStore::open(&out).unwrap();
    let io = Io::open();
    for name in ["text_embedding", "motion_embedding"] {
        let (err, bound) = embedding_error(&got.f32(name).unwrap(), &io.t(name));
        assert!(err <= bound, "{name}: max |err| {err} > {bound}");
    }
}

#[test]
fn eval_embed_refuses_unsorted_captions_and_short_motions() {
    let io = Io::open();
    let mut b = CpuBackend::new();
    let e = Evaluator::load(&mut b, &load_evaluator(&fixture("evaluator/evaluator_dev.finest.tar")).unwrap()).unwrap();
    let (we, po, mo) = (io.t("word_embs"), io.t("pos_ohot"), io.t("motions"));
    let (mut cl, ml) = (io.lens("cap_lens"), io.lens("m_lens"));
    cl.reverse();
    let msg = e.co_embeddings(&mut b, &CoInputs { word_embs: &we, pos_ohot: &po, cap_lens: &cl, motions: &mo, m_lens: &ml }).unwrap_err().to_string();
    assert!(msg.contains("descending"), "{msg}");
    cl.reverse();
    let short: Vec<usize> = ml.iter().map(|_| 3).collect();
    let msg = e.co_embeddings(&mut b, &CoInputs { word_embs: &we, pos_ohot: &po, cap_lens: &cl, motions: &mo, m_lens: &short }).unwrap_err().to_string();
    assert!(msg.contains("length 3 frames"), "{msg}");
}

#[derive(serde::Deserialize)]
struct Official {
    fid: f64,
    r_precision_top3_counts: [usize; 3],
    matching_score_sum: f64,
    diversity_pairs: [Vec<usize>; 2],
    diversity: f64,
}

fn official() -> Official {
    serde_json::from_slice(&std::fs::read(fixture("evaluator/evaluator_dev.metrics.json")).unwrap()).unwrap()
}

#[test]
fn metrics_match_the_official_functions() {
    let o = official();
    let arr = |n: &str| read_npy_f64(fixture(&format!("evaluator/evaluator_dev.{n}.npy"))).unwrap();
    let ((sa, a), (_, b)) = (arr("act_a"), arr("act_b"));
    let d = sa[1];
    let fid = metrics::fid(&a, &b, d).unwrap();
    let rel = (fid - o.fid).abs() / o.fid.abs();
    eprintln!("FID {fid} vs official {} (relative error {rel:.2e})", o.fid);
    assert!(rel <= 1e-4, "FID {fid} vs {}", o.fid);
    let ((st, t), (_, m)) = (arr("text32"), arr("motion32"));
    let (counts, sum) = metrics::r_precision(&t, &m, st[1], 3);
    assert_eq!(counts, o.r_precision_top3_counts.to_vec(), "R-precision hits at top 1/2/3");
    assert!((sum - o.matching_score_sum).abs() <= 1e-9 * o.matching_score_sum.abs(), "matching score {sum} vs {}", o.matching_score_sum);
    let div = metrics::diversity_with_pairs(&a, d, &o.diversity_pairs[0], &o.diversity_pairs[1]);
    assert!((div - o.diversity).abs() <= 1e-9 * o.diversity, "diversity {div} vs {}", o.diversity);
}

#[test]
fn metrics_command_gives_the_official_numbers() {
    let o = official();
    let pairs = tmp("pairs.json");
    std::fs::write(&pairs, serde_json::to_string(&o.diversity_pairs).unwrap()).unwrap();
    let f = |n: &str| fixture(&format!("evaluator/evaluator_dev.{n}.npy"));
    let out = run_ok(bin().arg("metrics").arg("--text").arg(f("text32")).arg("--motion").arg(f("motion32")).arg("--reference").arg(f("act_a")).arg("--generated").arg(f("act_b")).arg("--diversity-pairs").arg(&pairs).arg("--json"));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let num = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {out}"));
    assert!((num("fid") - o.fid).abs() <= 1e-4 * o.fid, "{out}");
    let r: Vec<f64> = v["r_precision"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(r, o.r_precision_top3_counts.iter().map(|&c| c as f64 / 32.0).collect::<Vec<_>>(), "{out}");
    assert!((num("matching_score") - o.matching_score_sum / 32.0).abs() <= 1e-9, "{out}");
    assert!((num("diversity_reference") - o.diversity).abs() <= 1e-9 * o.diversity, "{out}");
    // Seeded draws: the same seed, the same numbers; 300 rows take 100 pairs.
    let seeded = |seed: &str| run_ok(bin().arg("metrics").arg("--reference").arg(f("act_a")).arg("--generated").arg(f("act_b")).args(["--json", "--seed", seed]));
    assert_eq!(seeded("3"), seeded("3"));
    assert_ne!(seeded("3"), seeded("4"));
    // A row count that is not a multiple of 32 is refused by name.
    let out = bin().arg("metrics").arg("--text").arg(f("act_a")).arg("--motion").arg(f("act_b")).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("multiple of 32") && err.contains("act_a"), "{err}");
}

fn mini() -> PathBuf {
    fixture("humanml3d_mini")
}

#[test]
fn glove_files_and_word_vectorizer() {
    let g = Glove::read(&mini().join("glove"), "our_vab").unwrap();
    assert_eq!(g.dim(), 300);
    let w = WordVectorizer::new(g);
    // A VIP word takes its list's class over its tag; a word outside the vocabulary is unk/OTHER.
    let (walk, class) = w.lookup("walk/VERB").unwrap();
    assert_eq!(class, pos_index("Act_VIP"));
    assert_eq!(walk, w.glove.vector("walk").unwrap());
    assert_eq!(w.lookup("left/ADJ").unwrap().1, pos_index("Loc_VIP"));
    assert_eq!(w.lookup("arm/NOUN").unwrap().1, pos_index("Body_VIP"));
    assert_eq!(w.lookup("person/NOUN").unwrap().1, pos_index("NOUN"));
    assert_eq!(w.lookup("person/XYZ").unwrap().1, pos_index("OTHER"));
    let (v, class) = w.lookup("crawl/VERB").unwrap();
    assert_eq!((v, class), (w.glove.vector("unk").unwrap(), pos_index("OTHER")));
    assert!(w.lookup("noslash").is_err());
}

#[test]
fn glove_pickles_with_code_are_refused() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval-glove-evil");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(mini().join("glove/our_vab_data.npy"), dir.join("our_vab_data.npy")).unwrap();
    std::fs::copy(mini().join("glove/our_vab_idx.pkl"), dir.join("our_vab_idx.pkl")).unwrap();
    // pickle.dumps of os.system('true') at protocol 2.
    std::fs::write(dir.join("our_vab_words.pkl"), b"\x80\x02cposix\nsystem\nq\x00X\x04\x00\x00\x00trueq\x01\x85q\x02Rq\x03.").unwrap();
    let msg = Glove::read(&dir, "our_vab").unwrap_err().to_string();
    assert!(msg.contains("posix.system") && msg.contains("our_vab_words.pkl"), "{msg}");
}

#[test]
fn test_split_reader_follows_the_official_rules() {
    let split = TestSplit::read(&mini(), SplitRules::for_channels(263).unwrap()).unwrap();
    let ids = std::fs::read_to_string(mini().join("test.txt")).unwrap().lines().filter(|l| !l.trim().is_empty()).count();
    assert_eq!(split.ids, ids);
    // Clips shorter than 40 frames are dropped, every kept motion is 40..200 frames.
    for (id, why) in &split.skipped {
        let n = read_npy_f64(mini().join(format!("new_joint_vecs/{id}.npy"))).unwrap().0[0];
        assert!(!(40..200).contains(&n), "{id} skipped ({why}) with {n} frames");
    }
    assert!(!split.skipped.is_empty(), "the mini split has short clips");
    assert!(split.items.iter().all(|i| (40..200).contains(&i.motion.shape[0])));
    // Time-tagged captions are sub-clips of their own: 000107 line 2 is 0.5#8.6 (frames 10..172).
    let sub = split.items.iter().find(|i| i.name.starts_with("000107#")).expect("a sub-clip of 000107");
    assert_eq!(sub.captions.len(), 1);
    let whole = read_npy_f64(mini().join("new_joint_vecs/000107.npy")).unwrap();
    assert_eq!(sub.motion.shape[0], 172.min(whole.0[0]) - 10);
    assert_eq!(sub.motion.data[0] as f64, whole.1[10 * 263]);
    // Draws: 22 tokens with sos first, a crop of a multiple of 4 frames, normalized, zero past it.
    let words = WordVectorizer::new(Glove::read(&mini().join("glove"), "our_vab").unwrap());
    let mean = attt2m::io::npy::read_npy_f32(mini().join("Mean.npy")).unwrap();
    let std = attt2m::io::npy::read_npy_f32(mini().join("Std.npy")).unwrap();
    let mut rng = Rng::new(5);
    let rules = split.rules;
    let mut shorter = 0;
    for _ in 0..30 {
        for item in &split.items {
            let s = sample(item, &rules, &words, &mean.data, &std.data, &mut rng).unwrap();
            assert_eq!(s.word_embs.len(), 22 * 300);
            assert_eq!(&s.word_embs[..300], words.glove.vector("sos").unwrap());
            assert_eq!(s.sent_len, item.captions.iter().find(|c| c.text == s.caption).unwrap().tokens.len().min(20) + 2);
            assert_eq!(s.m_length % 4, 0);
            let full = item.motion.shape[0] / 4 * 4;
            assert!(s.m_length == full || s.m_length == full - 4);
            shorter += usize::from(s.m_length != full);
            assert!(s.motion[s.m_length * 263..].iter().all(|&v| v == 0.0));
            assert_eq!(s.motion.len(), 196 * 263);
        }
    }
    let draws = 30 * split.items.len();
    assert!((shorter as f64 / draws as f64 - 1.0 / 3.0).abs() < 0.05, "{shorter} of {draws} crops one unit shorter");
}

/// `attt2m synth --small` for the mini split (263 channels, as its features).
fn small_bundle() -> PathBuf {
    static BUNDLE: OnceLock<PathBuf> = OnceLock::new();
    BUNDLE
        .get_or_init(|| {
            let p = tmp("small.safetensors");
            run_ok(bin().args(["synth", "--small", "--dataset", "t2m", "--seed", "3", "--out"]).arg(&p));
            assert_eq!(WeightStore::open(&p).unwrap().shape("mean"), Some(&[263][..]), "the small bundle makes the mini split's 263 channels");
            p
        })
        .clone()
}

fn eval_cmd(extra: &[&str]) -> Command {
    let mut c = bin();
    c.arg("eval").arg("--weights").arg(small_bundle()).arg("--dataset").arg(mini()).arg("--evaluator").arg(fixture("evaluator/evaluator_dev.finest.tar")).arg("--glove").arg(mini().join("glove")).args(["--quiet"]).args(extra);
    c
}

#[test]
fn eval_runs_end_to_end_on_the_mini_split() {
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let report = tmp("report.json");
    let t = std::time::Instant::now();
    let table = run_ok(eval_cmd(&["--repeats", "2", "--seed", "7", "--out"]).arg(&report));
    eprintln!("attt2m eval, 2 repetitions on the mini split: {:.1} s\n{table}", t.elapsed().as_secs_f64());
    assert!(table.contains("Real motion") && table.contains("Top-1") && table.contains("FID") && table.contains("per repetition"), "{table}");
    let json = std::fs::read_to_string(&report).unwrap();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let reps = v["repeats"].as_array().unwrap();
    assert_eq!(reps.len(), 2);
    for r in reps {
        assert_eq!(r["texts"].as_u64().unwrap() % 32, 0);
        for row in ["real", "generated"] {
            let rp: Vec<f64> = r[row]["r_precision"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert!(rp.windows(2).all(|w| w[0] <= w[1]) && rp.iter().all(|&x| (0.0..=1.0).contains(&x)), "{row}: {rp:?}");
            assert!(r[row]["matching_score"].as_f64().unwrap() > 0.0);
        }
        assert!(r["generated"]["fid"].as_f64().unwrap() > 0.0);
        assert!(r["real"]["fid"].is_null());
    }
    assert!(v["generated"]["r_precision"][0]["ci"].as_f64().is_some());
    // The same seed gives the same numbers (JSON on stdout); another seed other ones.
    let a = run_ok(&mut eval_cmd(&["--repeats", "1", "--seed", "7", "--json"]));
    let b: serde_json::Value = serde_json::from_str(&a).unwrap();
    assert_eq!(b["repeats"][0]["generated"], reps[0]["generated"], "seed 7, repetition 0, twice");
    assert_eq!(b["repeats"][0]["real"], reps[0]["real"]);
    // Another seed (and the model in f16, the evaluator staying f32) gives other numbers.
    let c: serde_json::Value = serde_json::from_str(&run_ok(&mut eval_cmd(&["--repeats", "1", "--seed", "8", "--f16", "--json"]))).unwrap();
    assert_ne!(c["repeats"][0]["generated"], reps[0]["generated"]);
    assert!(c["repeats"][0]["generated"]["fid"].as_f64().unwrap() > 0.0);
}

#[test]
fn eval_scores_vq_reconstructions_and_multimodality() {
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let v: serde_json::Value = serde_json::from_str(&run_ok(&mut eval_cmd(&["--repeats", "1", "--batches", "1", "--vq", "--json"]))).unwrap();
    assert_eq!(v["mode"], "vq_reconstruction");
    assert_eq!(v["repeats"][0]["texts"], 32, "--batches 1");
    assert!(v["repeats"][0]["generated"]["fid"].as_f64().unwrap() >= 0.0);
    let v: serde_json::Value = serde_json::from_str(&run_ok(&mut eval_cmd(&["--repeats", "1", "--batches", "1", "--mm", "--json"]))).unwrap();
    let mm = v["repeats"][0]["generated"]["multimodality"].as_f64().expect("MultiModality with --mm");
    assert!(mm > 0.0);
}

fn eval_with(dataset: &Path, evaluator: &Path, glove: &Path) -> (bool, String) {
    let out = bin().arg("eval").arg("--weights").arg(small_bundle()).arg("--dataset").arg(dataset).arg("--evaluator").arg(evaluator).arg("--glove").arg(glove).args(["--repeats", "1", "--quiet"]).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn eval_names_bad_inputs() {
    let finest = fixture("evaluator/evaluator_dev.finest.tar");
    let (ok, err) = eval_with(&mini(), &finest, &mini());
    assert!(!ok && err.contains("our_vab_data.npy"), "{err}");
    let (ok, err) = eval_with(&fixture("evaluator"), &finest, &mini().join("glove"));
    assert!(!ok && err.contains("test.txt"), "{err}");
    let (ok, err) = eval_with(&mini(), &small_bundle(), &mini().join("glove"));
    assert!(!ok && err.contains("movement_encoder"), "{err}");
}

/// Writes a copy of the eval-embed inputs with `edit` applied to its tensors.
fn edited_inputs(name: &str, edit: impl Fn(&mut std::collections::BTreeMap<String, attt2m::io::weights::StoredTensor>)) -> PathBuf {
    let io = Io::open();
    let mut t = io.store.tensors.clone();
    edit(&mut t);
    let p = tmp(name);
    attt2m::io::weights::write_safetensors(&p, &t, &Default::default()).unwrap();
    p
}

#[test]
fn hostile_inputs_fail_cleanly_and_write_nothing() {
    use attt2m::io::weights::StoredTensor;
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval-hostile-out");
    let _ = std::fs::remove_dir_all(&out_dir);
    std::fs::create_dir_all(&out_dir).unwrap();
    let out = out_dir.join("out.safetensors");
    let garbage = tmp("garbage.bin");
    std::fs::write(&garbage, [0x5a; 512]).unwrap();
    let evil = tmp("evil.tar");
    {
        use std::io::Write;
        let mut z = zip::ZipWriter::new(std::fs::File::create(&evil).unwrap());
        z.start_file("archive/data.pkl", zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(b"\x80\x02cposix\nsystem\nq\x00X\x0b\x00\x00\x00touch pwnedq\x01\x85q\x02Rq\x03.").unwrap();
        z.finish().unwrap();
    }
    let ascending = edited_inputs("ascending.safetensors", |t| {
        let v = t["cap_lens"].to_i32().unwrap();
        let mut r = v.clone();
        r.reverse();
        t.insert("cap_lens".into(), StoredTensor::from_i32(&[r.len()], &r));
    });
    let no_mlens = edited_inputs("no-mlens.safetensors", |t| {
        t.remove("m_lens");
    });
    let one_d = tmp("one-d.npy");
    std::fs::copy(fixture("humanml3d_mini/Mean.npy"), &one_d).unwrap();
    let bad_pairs = tmp("bad-pairs.json");
    std::fs::write(&bad_pairs, "[[0, 1], [2, 300]]").unwrap();
    let (finest, io) = (fixture("evaluator/evaluator_dev.finest.tar"), fixture("evaluator/evaluator_dev.io.safetensors"));
    let f = |n: &str| fixture(&format!("evaluator/evaluator_dev.{n}.npy"));
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let embed = |inputs: &Path, evaluator: &Path, out: &Path| vec!["eval-embed".into(), "--evaluator".into(), s(evaluator), "--inputs".into(), s(inputs), "--out".into(), s(out)];
    let cases: Vec<(Vec<String>, i32, Vec<&str>)> = vec![
        (embed(&garbage, &finest, &out), 1, vec!["garbage.bin"]),
        (embed(&io, &evil, &out), 1, vec!["evil.tar", "posix.system"]),
        (embed(&io, &garbage, &out), 1, vec!["garbage.bin", "finest.tar"]),
        (embed(&io, &finest, &io), 1, vec!["--out", "--inputs"]),
        (embed(&ascending, &finest, &out), 1, vec!["ascending.safetensors", "descending"]),
        (embed(&no_mlens, &finest, &out), 1, vec!["m_lens"]),
        (embed(&io, &finest, &out_dir.join("nodir/x.safetensors")), 1, vec!["does not exist"]),
        (vec!["metrics".into(), "--text".into(), s(&one_d), "--motion".into(), s(&one_d)], 1, vec!["one-d.npy", "(N, D)"]),
        (vec!["metrics".into(), "--text".into(), s(&f("text32"))], 2, vec!["--motion"]),
        (vec!["metrics".into(), "--reference".into(), s(&f("act_a")), "--generated".into(), s(&f("act_b")), "--diversity-pairs".into(), s(&bad_pairs)], 1, vec!["bad-pairs.json", "300"]),
        (vec!["metrics".into()], 1, vec!["--text", "--reference"]),
        (vec!["eval".into(), "--dataset".into(), s(&mini()), "--evaluator".into(), s(&finest), "--glove".into(), s(&mini()), "--repeats".into(), "0".into()], 2, vec!["--repeats"]),
        (vec!["eval".into(), "--dataset".into(), s(&mini()), "--evaluator".into(), s(&finest), "--glove".into(), s(&mini()), "--mm".into(), "--vq".into()], 2, vec!["--mm", "--vq"]),
        (vec!["eval".into(), "--weights".into(), s(&small_bundle()), "--dataset".into(), s(&mini()), "--evaluator".into(), s(&finest), "--glove".into(), s(&mini().join("glove")), "--batches".into(), "99".into()], 1, vec!["--batches 99", "batch(es) of 32", "give 1 to"]),
        (vec!["eval".into(), "--weights".into(), s(&finest), "--dataset".into(), s(&mini()), "--evaluator".into(), s(&finest), "--glove".into(), s(&mini().join("glove")), "--out".into(), s(&finest)], 1, vec!["--out", "--weights"]),
    ];
    let before = std::fs::read(&finest).unwrap();
    for (args, code, needles) in cases {
        let o = bin().env_remove("ATTT2M_WEIGHTS").args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: the message lacks `{n}`: {err}");
        }
        assert_eq!(std::fs::read_dir(&out_dir).unwrap().count(), 0, "{args:?} left a file");
    }
    assert_eq!(std::fs::read(&finest).unwrap(), before, "an input was changed");
    assert!(!Path::new("pwned").exists());
}
