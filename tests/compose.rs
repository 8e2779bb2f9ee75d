//! Long motions (issue 23) on lavapipe with small synthetic bundles: composed scripts come out
//! as one clip of the asked length, windows slide within the model's block, a continuation keeps
//! the clip's codes exactly, long decodes and encodes in windows equal one pass, and the CLI
//! writes the whole sequence with its segments.

use attt2m::backend::GpuBackend;
use attt2m::engine::{ComposeOptions, Engine, GenerateOptions, Hooks, Length, Prefix, PromptOptions, Segment, DEFAULT_KEEP};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::io::motion::joints::normalize;
use attt2m::io::tokenizer::ClipTokenizer;
use attt2m::io::weights::WeightStore;
use attt2m::model::sampler::SampleOptions;
use attt2m::{Error, Tensor};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, OnceLock};

const FIX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");

fn store() -> &'static WeightStore {
    static S: OnceLock<WeightStore> = OnceLock::new();
    S.get_or_init(|| {
        let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 8, true);
        WeightStore::from_parts("synthetic", t, m)
    })
}

fn engine() -> Engine<GpuBackend> {
    let gpu = Arc::new(Gpu::new(None).unwrap());
    Engine::load(GpuBackend::new(gpu, WeightDType::F32), store(), ClipTokenizer::embedded().unwrap()).unwrap()
}

fn seg(text: &str, seconds: f32) -> Segment {
    Segment::new(text, Some(Length::Seconds(seconds)))
}

fn opts(seed: u64) -> ComposeOptions {
    ComposeOptions { sampling: SampleOptions { seed, ..Default::default() }, ..Default::default() }
}

/// The 012314 clip's dataset features.
fn clip() -> Tensor {
    attt2m::io::npy::read_npy_f32(Path::new(FIX).join("humanml3d/012314_features.npy")).unwrap()
}

#[test]
fn four_prompts_make_one_clip_of_the_asked_length_decoded_in_one_piece() {
    let mut e = engine();
    let script = [seg("a person walks forward", 6.0), seg("a person jumps twice", 5.0), seg("a person sits down", 6.0), seg("a person waves", 6.0)];
    let c = e.compose(&script, &opts(3)).unwrap();
    let m = &c.motions[0];
    // 20 fps, 4 frames a code: 30 + 25 + 30 + 30 codes, 23 s.
    let want = [30, 25, 30, 30];
    assert_eq!(m.segments.iter().map(|s| s.codes.len()).collect::<Vec<_>>(), want);
    assert_eq!(m.codes.len(), 115);
    assert_eq!(m.motion.num_frames(), 460);
    assert_eq!(m.motion.num_frames() as f32 / m.motion.fps, 23.0);
    let mut at = 0;
    for (k, s) in m.segments.iter().enumerate() {
        assert_eq!((s.codes.start, s.frames.start), (at, at * 4), "segment {k} starts where the last ended");
        at = s.codes.end;
        assert_eq!(s.text, script[k].text);
        // Every window fits the model's 50 codes, keeps at most DEFAULT_KEEP and follows its context.
        for w in &s.windows {
            assert!(w.context.len() <= DEFAULT_KEEP && w.context.end == w.new.start && w.new.end - w.context.start <= 50, "{w:?}");
            assert_eq!(w.context.len(), DEFAULT_KEEP.min(w.context.end), "{w:?}");
        }
        assert_eq!(s.windows.first().unwrap().new.start, s.codes.start);
        assert_eq!(s.windows.last().unwrap().new.end, s.codes.end);
    }
    // Segments after the first start with 24 codes of context, so 30 codes need two windows.
    assert_eq!(m.segments.iter().map(|s| s.windows.len()).collect::<Vec<_>>(), [1, 1, 2, 2]);
    assert_eq!(m.boundaries(), [120, 220, 340]);
    assert_eq!(m.slides(4), [324, 444]);
    // One decode of the whole sequence: the motion equals decoding every code at once.
    let whole = e.decode_motion(&m.codes, usize::MAX).unwrap();
    assert_eq!(whole.features, m.motion.features);
    // The same seed gives the same motion; another sample draws another. Samples of fixed
    // lengths run as one batch, and give what each gives alone.
    let again = e.compose(&script, &ComposeOptions { samples: 3, ..opts(3) }).unwrap();
    assert_eq!(again.motions[0].codes, m.codes);
    assert_ne!(again.motions[1].codes, m.codes);
    let one_by_one = e.compose(&script, &ComposeOptions { samples: 3, batch_size: Some(1), ..opts(3) }).unwrap();
    for (a, b) in again.motions.iter().zip(&one_by_one.motions) {
        assert_eq!((a.sample, &a.codes), (b.sample, &b.codes));
        assert_eq!(a.motion.features, b.motion.features);
    }
}

#[test]
fn sixty_prompts_make_ten_minutes_with_bounded_windows() {
    let mut e = engine();
    let acts = ["walks forward", "jumps", "sits down", "waves", "turns left", "runs", "kicks", "crouches", "spins", "stretches"];
    let script: Vec<Segment> = (0..60).map(|i| seg(&format!("a person {}", acts[i % acts.len()]), 10.0)).collect();
    let seen = std::sync::Mutex::new((0usize, 0usize));
    let mut hooks = Hooks::progress(|p| {
        if p.phase != attt2m::engine::Phase::Sampling {
            return true;
        }
        let s = p.segment.expect("a composition reports its segment");
        let mut g = seen.lock().unwrap();
        assert!(s.index >= g.0 && s.count == 60 && p.codes.len() == 1 && p.codes[0].len() == p.step + 1 && p.max_steps == 3000, "{s:?} {}", p.step);
        *g = (s.index, g.1 + 1);
        true
    });
    let c = e.compose_with(&script, &opts(1), &mut hooks).unwrap();
    drop(hooks);
    let m = &c.motions[0];
    assert_eq!(*seen.lock().unwrap(), (59, 3000), "one report per code");
    assert_eq!(m.codes.len(), 3000);
    assert!(m.segments.iter().all(|s| s.codes.len() == 50));
    assert_eq!(m.motion.num_frames(), 12000);
    assert_eq!(m.motion.num_frames() as f32 / m.motion.fps, 600.0);
    assert!(m.motion.joints.data.iter().all(|v| v.is_finite()));
    // Windows of at most 50 codes: the device never holds more than one block of KV cache.
    let windows: Vec<_> = m.segments.iter().flat_map(|s| s.windows.iter()).collect();
    assert!(windows.iter().all(|w| w.new.end - w.context.start <= 50 && !w.new.is_empty()));
    assert_eq!(windows.len(), 1 + 59 * 2);
    // The decoder ran in windows of 256 codes: the same frames as one pass.
    let whole = e.decode_motion(&m.codes, usize::MAX).unwrap();
    let (a, b) = (whole.features.as_ref().unwrap(), m.motion.features.as_ref().unwrap());
    let worst = a.data.iter().zip(&b.data).map(|(x, y)| (x - y).abs() / (1e-4 + x.abs())).fold(0f32, f32::max);
    assert!(worst <= 1e-4, "windowed decode differs from one pass by {worst}");
}

#[test]
fn a_continuation_keeps_the_clips_codes_exactly() {
    let mut e = engine();
    let raw = clip();
    let codes = e.encode_clip(&raw).unwrap();
    assert_eq!(codes.len(), raw.shape[0] / 4);
    // The clip's codes are the VQ-VAE's codes of the clip normalised with the bundle's statistics.
    let (mean, std) = (store().f32("mean").unwrap(), store().f32("std").unwrap());
    let gpu = Arc::new(Gpu::new(None).unwrap());
    let mut b = GpuBackend::new(gpu, WeightDType::F32);
    let vq = attt2m::model::vqvae::VqVae::load(&mut b, store()).unwrap();
    assert_eq!(vq.encode(&mut b, &normalize(&raw, &mean, &std).unwrap()).unwrap(), codes);
    for (script, prefix) in [(vec![Segment::new("a person jumps", None)], Prefix::Clip(raw.clone())), (vec![seg("a person jumps", 3.0), seg("a person sits down", 2.0)], Prefix::Codes(codes.clone()))] {
        let c = e.compose(&script, &ComposeOptions { prefix, ..opts(5) }).unwrap();
        let m = &c.motions[0];
        assert_eq!(m.prefix, 0..codes.len());
        assert_eq!(m.codes[..codes.len()], codes[..]);
        assert_eq!(m.segments[0].codes.start, codes.len());
        assert_eq!(m.segments[0].windows[0].context, codes.len() - DEFAULT_KEEP..codes.len());
        assert_eq!(m.motion.num_frames(), m.codes.len() * 4);
        assert_eq!(m.boundaries()[0], codes.len() * 4, "the first segment starts where the clip ends");
    }
}

#[test]
fn without_kept_codes_a_segment_is_its_prompt_alone_and_with_them_it_follows_the_context() {
    let mut e = engine();
    let greedy = SampleOptions { greedy: true, ..Default::default() };
    let alone = e
        .generate(&["a person sits down"], &GenerateOptions { sampling: greedy.clone(), per_prompt: vec![PromptOptions { length: Some(Length::Codes(10)), ..Default::default() }], ..Default::default() })
        .unwrap();
    let run = |e: &mut Engine<GpuBackend>, first: &str, keep: usize| {
        let script = [Segment::new(first, Some(Length::Codes(12))), Segment::new("a person sits down", Some(Length::Codes(10)))];
        let c = e.compose(&script, &ComposeOptions { sampling: greedy.clone(), keep, ..Default::default() }).unwrap();
        c.motions[0].codes[12..].to_vec()
    };
    assert_eq!(run(&mut e, "a person walks", 0), alone.motions[0].codes, "keep 0: the second segment is its prompt alone");
    assert_eq!(run(&mut e, "a person runs fast", 0), alone.motions[0].codes);
    let (a, b) = (run(&mut e, "a person walks", 12), run(&mut e, "a person kicks high", 12));
    assert!(a != b || a != alone.motions[0].codes, "with context, the second segment depends on the codes before it");
}

#[test]
fn free_segments_end_at_end_or_a_window_and_lengths_round_to_codes() {
    let mut e = engine();
    let sampling = SampleOptions { seed: 9, min_tokens: 3, max_tokens: Some(40), ..Default::default() };
    let script = [Segment::new("a person walks", None), Segment::new("a person waves", Some(Length::Frames(37))), Segment::new("a person turns", None)];
    let c = e.compose(&script, &ComposeOptions { sampling, samples: 3, ..Default::default() }).unwrap();
    for m in &c.motions {
        let n: Vec<usize> = m.segments.iter().map(|s| s.codes.len()).collect();
        assert!((3..=40).contains(&n[0]) && (3..=40).contains(&n[2]), "{n:?}");
        assert_eq!(n[1], 9, "37 frames round to 9 codes");
    }
    // A segment longer than the window slides within itself.
    let c = e.compose(&[seg("a person walks a long way", 30.0)], &opts(2)).unwrap();
    let s = &c.motions[0].segments[0];
    assert_eq!(s.codes.len(), 150);
    assert_eq!(s.windows.iter().map(|w| (w.context.len(), w.new.len())).collect::<Vec<_>>(), [(0, 50), (24, 26), (24, 26), (24, 26), (24, 22)]);
}

#[test]
fn bad_scripts_are_refused_naming_what_is_wrong() {
    let mut e = engine();
    for (spec, want) in [("walk#6", Some(Some(6.0))), ("walk#", Some(None)), ("walk", Some(None)), ("a #1 fan#2.5", Some(Some(2.5))), ("#5", None), ("walk#abc", None), ("walk#-1", None), ("walk#inf", None)] {
        match (Segment::parse(spec), want) {
            (Ok(s), Some(len)) => assert_eq!(s.length, len.map(Length::Seconds), "{spec}"),
            (Err(err), None) => assert!(err.to_string().contains(spec), "{spec}: {err}"),
            (got, want) => panic!("{spec}: {got:?}, wanted {want:?}"),
        }
    }
    assert_eq!(Segment::parse("a #1 fan#2.5").unwrap().text, "a #1 fan");
    let err = e.compose(&[seg("walk", 2.0)], &ComposeOptions { keep: 50, ..opts(0) }).unwrap_err();
    assert!(matches!(&err, Error::BadOption { option, .. } if *option == "keep"), "{err:?}");
    let err = e.compose(&[], &opts(0)).unwrap_err();
    assert!(err.to_string().contains("segment"), "{err}");
    let err = e.compose(&[seg("walk", 0.05)], &opts(0)).unwrap_err();
    assert!(err.to_string().contains("segment 0"), "{err}");
    let err = e.compose(&[seg("walk", 2.0)], &ComposeOptions { prefix: Prefix::Codes(vec![1, 99999]), ..opts(0) }).unwrap_err();
    assert!(err.to_string().contains("99999"), "{err}");
    let err = e.compose(&[seg("walk", 2.0)], &ComposeOptions { prefix: Prefix::Clip(Tensor::zeros(&[40, 100])), ..opts(0) }).unwrap_err();
    assert!(err.to_string().contains("263"), "{err}");
    // Cancelled mid-way: a typed error, and the engine composes the same motion afterwards.
    let want = e.compose(&[seg("walk", 4.0), seg("sit", 4.0)], &opts(4)).unwrap();
    let err = e.compose_with(&[seg("walk", 4.0), seg("sit", 4.0)], &opts(4), &mut Hooks::progress(|p| p.step < 25)).unwrap_err();
    assert!(matches!(err, Error::Cancelled), "{err:?}");
    assert_eq!(e.compose(&[seg("walk", 4.0), seg("sit", 4.0)], &opts(4)).unwrap().motions[0].codes, want.motions[0].codes);
}

#[test]
fn long_encodes_and_decodes_in_windows_equal_one_pass() {
    let gpu = Arc::new(Gpu::new(None).unwrap());
    let mut b = GpuBackend::new(gpu, WeightDType::F32);
    let vq = attt2m::model::vqvae::VqVae::load(&mut b, store()).unwrap();
    let (mean, std) = (store().f32("mean").unwrap(), store().f32("std").unwrap());
    // Four copies of the clip and 3 trailing frames: 803 frames, 200 codes.
    let raw = clip();
    let mut data = Vec::new();
    for _ in 0..4 {
        data.extend_from_slice(&raw.data);
    }
    data.extend_from_slice(&raw.data[..3 * 263]);
    let frames = data.len() / 263;
    let x = normalize(&Tensor::new(vec![frames, 263], data).unwrap(), &mean, &std).unwrap();
    let one = vq.encode(&mut b, &x).unwrap();
    assert_eq!(one.len(), frames / 4);
    for chunk in [3, 16, 64] {
        assert_eq!(vq.encode_long(&mut b, &x, chunk).unwrap(), one, "encode in windows of {chunk}");
    }
    let whole = vq.decode(&mut b, &one).unwrap();
    for chunk in [5, 50] {
        let got = vq.decode_long(&mut b, &one, chunk).unwrap();
        assert_eq!(got.shape, whole.shape);
        let worst = got.data.iter().zip(&whole.data).map(|(g, w)| (g - w).abs() - 1e-5 * w.abs()).fold(0f32, f32::max);
        assert!(worst <= 1e-5, "decode in windows of {chunk}: off by {worst}");
    }
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env_remove("ATTT2M_WEIGHTS");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("compose-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], dir: &Path) -> String {
    let o = bin().args(args).current_dir(dir).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn the_cli_composes_continues_and_measures_seams() {
    let d = tmp("cli");
    run(&["synth", "--small", "--seed", "8", "--out", "b.st"], &d);
    std::fs::write(d.join("script.txt"), "// a morning\na person walks forward#6\n\na person jumps twice#5\na person sits down#6\na person waves#\n").unwrap();
    let f = Path::new(FIX).join("humanml3d/012314_features.npy");
    let f = f.to_str().unwrap();
    run(&["generate", "--quiet", "--weights", "b.st", "--compose-file", "script.txt", "--seed", "2", "--out", "m.bvh", "--out", "m.npy", "--codes-out", "c.json", "--segments-out", "s.json", "--attention-png", "a.png"], &d);
    let codes: Vec<u32> = serde_json::from_slice(&std::fs::read(d.join("c.json")).unwrap()).unwrap();
    let segs: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("s.json")).unwrap()).unwrap();
    let s = segs["segments"].as_array().unwrap();
    assert_eq!(s.len(), 4);
    let lens: Vec<u64> = s.iter().map(|s| s["codes"][1].as_u64().unwrap() - s["codes"][0].as_u64().unwrap()).collect();
    assert_eq!(lens[..3], [30, 25, 30]);
    assert!((1..=50).contains(&lens[3]));
    assert_eq!(codes.len() as u64, lens.iter().sum::<u64>());
    assert_eq!(segs["frames"].as_u64().unwrap(), 4 * codes.len() as u64);
    assert_eq!(s[1]["text"], "a person jumps twice");
    assert_eq!(s[1]["seconds"][0].as_f64().unwrap(), 6.0);
    let bvh = std::fs::read_to_string(d.join("m.bvh")).unwrap();
    assert!(bvh.contains(&format!("Frames: {}", 4 * codes.len())), "one BVH of every frame");
    let png = std::fs::read(d.join("a.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // The same command with --compose flags gives the same files.
    run(&["generate", "--quiet", "--weights", "b.st", "--compose", "a person walks forward#6", "--compose", "a person jumps twice#5", "--compose", "a person sits down#6", "--compose", "a person waves#", "--seed", "2", "--out", "m2.bvh", "--codes-out", "c2.json"], &d);
    assert_eq!(std::fs::read(d.join("c2.json")).unwrap(), std::fs::read(d.join("c.json")).unwrap());
    assert_eq!(std::fs::read(d.join("m2.bvh")).unwrap(), bvh.as_bytes());

    // A continuation starts with exactly the codes `encode --weights --features` gives.
    run(&["encode", "--weights", "b.st", "--features", f, "--out", "clip.json"], &d);
    let clip: Vec<u32> = serde_json::from_slice(&std::fs::read(d.join("clip.json")).unwrap()).unwrap();
    for extra in [&["--text", "a person jumps"][..], &["--compose", "a person jumps#2", "--compose", "a person sits#3"][..]] {
        let mut args = vec!["generate", "--quiet", "--weights", "b.st", "--continue-from", f, "--seed", "4", "--out", "k.bvh", "--codes-out", "k.json"];
        args.extend_from_slice(extra);
        run(&args, &d);
        let k: Vec<u32> = serde_json::from_slice(&std::fs::read(d.join("k.json")).unwrap()).unwrap();
        assert_eq!(k[..clip.len()], clip[..], "{extra:?}");
        assert!(k.len() > clip.len());
    }
    // Two prompts continue the clip separately.
    run(&["generate", "--quiet", "--weights", "b.st", "--continue-from", f, "--text", "a person jumps", "--text", "a person kneels", "--out", "n.bvh"], &d);
    assert!(d.join("n-p0-s0.bvh").is_file() && d.join("n-p1-s0.bvh").is_file());

    // The seam report: every kind of place measured.
    let out = run(&["seams", "--weights", "b.st", "--compose-file", "script.txt", "--samples", "3", "--json", "seams.json"], &d);
    assert!(out.contains("text switches") && out.contains("window slides"), "{out}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("seams.json")).unwrap()).unwrap();
    assert_eq!(r["switches"]["seams"].as_u64().unwrap(), 9);
    assert!(r["inside"]["speed"]["n"].as_u64().unwrap() > 100);
    assert!(r["switches"]["accel"]["mean"].as_f64().unwrap() > 0.0);
}

#[test]
fn a_pipelined_device_composes_the_same_motion() {
    // GPUs submit step s + 1 before reading step s's ids; lavapipe does not unless asked.
    let gpu = Arc::new(Gpu::with_options(&attt2m::gpu::RuntimeOptions { pipeline: Some(true), ..Default::default() }).unwrap());
    let mut piped = Engine::load(GpuBackend::new(gpu, WeightDType::F32), store(), ClipTokenizer::embedded().unwrap()).unwrap();
    assert!(piped.backend.pipelined);
    let mut plain = engine();
    plain.backend.pipelined = false;
    let sampling = SampleOptions { seed: 6, min_tokens: 2, max_tokens: Some(30), ..Default::default() };
    let script = [seg("a person walks", 14.0), Segment::new("a person waves", None), seg("a person sits", 3.0)];
    let opts = ComposeOptions { sampling, samples: 2, prefix: Prefix::Codes(vec![5, 6, 7]), ..Default::default() };
    let (a, b) = (piped.compose(&script, &opts).unwrap(), plain.compose(&script, &opts).unwrap());
    for (x, y) in a.motions.iter().zip(&b.motions) {
        assert_eq!(x.codes, y.codes);
        assert_eq!(x.segments.iter().map(|s| s.windows.clone()).collect::<Vec<_>>(), y.segments.iter().map(|s| s.windows.clone()).collect::<Vec<_>>());
    }
}
