//! The library as an integrator embeds it: progress and cancellation per step, a warm-up that
//! compiles every kernel of a generation, on lavapipe with a small synthetic bundle.

use attt2m::backend::GpuBackend;
use attt2m::engine::{CancelToken, Engine, GenerateOptions, Hooks, Phase};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::io::tokenizer::ClipTokenizer;
use attt2m::io::weights::WeightStore;
use attt2m::model::sampler::SampleOptions;
use attt2m::Error;
use std::sync::{Arc, Mutex};

fn engine() -> Engine<GpuBackend> {
    let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 6, true);
    let store = WeightStore::from_parts("synthetic", t, m);
    let gpu = Arc::new(Gpu::new(None).unwrap());
    Engine::load(GpuBackend::new(gpu, WeightDType::F32), &store, ClipTokenizer::embedded().unwrap()).unwrap()
}

fn opts(min: usize) -> GenerateOptions {
    GenerateOptions { sampling: SampleOptions { seed: 3, min_tokens: min, max_tokens: Some(12), ..Default::default() }, samples: 2, ..Default::default() }
}

#[test]
fn progress_reports_every_step_and_cancel_leaves_the_engine_usable() {
    let mut e = engine();
    let texts = ["a person walks", "a person waves"];
    let want = e.generate(&texts, &opts(12)).unwrap();
    // Every step is reported with the codes so far: prefixes of the final codes.
    let seen = Mutex::new(Vec::new());
    let phases = Mutex::new(Vec::new());
    let mut hooks = Hooks::progress(|p| {
        phases.lock().unwrap().push((p.phase, p.step, p.max_steps));
        if p.phase != Phase::Sampling {
            return true;
        }
        assert_eq!((p.rows.clone(), p.total_rows, p.max_steps), (0..4, 4, 12));
        seen.lock().unwrap().push((p.step, p.codes.to_vec()));
        true
    });
    let got = e.generate_with(&texts, &opts(12), &mut hooks).unwrap();
    drop(hooks);
    let seen = seen.into_inner().unwrap();
    // The phases in order, each step of each: the tokenizer, every CLIP block, the codes, every
    // decoder stage.
    let phases = phases.into_inner().unwrap();
    let order: Vec<Phase> = phases.iter().map(|p| p.0).fold(Vec::new(), |mut v, p| {
        if v.last() != Some(&p) {
            v.push(p);
        }
        v
    });
    assert_eq!(order, [Phase::Tokenize, Phase::Text, Phase::Sampling, Phase::Decode], "{phases:?}");
    for phase in [Phase::Text, Phase::Decode] {
        let steps: Vec<(usize, usize)> = phases.iter().filter(|p| p.0 == phase).map(|p| (p.1, p.2)).collect();
        assert!(steps.len() >= 2 && steps.iter().enumerate().all(|(i, &(s, n))| s == i && n == steps.len()), "{phase:?}: {steps:?}");
    }
    assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), (0..12).collect::<Vec<_>>());
    for (step, codes) in &seen {
        for (row, c) in codes.iter().enumerate() {
            assert_eq!(c[..], got.motions[row].codes[..step + 1]);
        }
    }
    assert_eq!(got.motions.iter().map(|m| &m.codes).collect::<Vec<_>>(), want.motions.iter().map(|m| &m.codes).collect::<Vec<_>>());
    // Watched, CLIP and the decoder run a pass per block or stage: the same bits.
    for (g, w) in got.motions.iter().zip(&want.motions) {
        assert_eq!(g.word_features.data, w.word_features.data);
        assert_eq!(g.motion.joints.data, w.motion.joints.data);
    }
    // A cancel within CLIP or the decoder stops there.
    for phase in [Phase::Text, Phase::Decode] {
        let err = e.generate_with(&texts, &opts(12), &mut Hooks::progress(|p| !(p.phase == phase && p.step == 1))).expect_err("cancelled");
        assert!(matches!(err, Error::Cancelled), "{phase:?}: {err:?}");
    }
    // The callback cancels at step 3: a typed error, then the same request gives the same motions.
    let err = e.generate_with(&texts, &opts(12), &mut Hooks::progress(|p| p.step < 3)).expect_err("cancelled");
    assert!(matches!(err, Error::Cancelled), "{err:?}");
    let again = e.generate(&texts, &opts(12)).unwrap();
    assert_eq!(again.motions.iter().map(|m| &m.codes).collect::<Vec<_>>(), want.motions.iter().map(|m| &m.codes).collect::<Vec<_>>());
}

#[test]
fn a_cancel_token_from_another_thread_stops_the_generation() {
    let mut e = engine();
    let token = CancelToken::new();
    let t2 = token.clone();
    // Another thread cancels once the generation has begun its steps.
    let (tx, rx) = std::sync::mpsc::channel::<()>();
    let canceller = std::thread::spawn(move || {
        rx.recv().unwrap();
        t2.cancel();
    });
    let tx = Mutex::new(Some(tx));
    let mut hooks = Hooks { cancel: Some(token.clone()), ..Hooks::progress(move |p| {
        if p.step == 1 {
            if let Some(tx) = tx.lock().unwrap().take() {
                tx.send(()).unwrap();
            }
            // Give the other thread its moment.
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        true
    }) };
    let err = e.generate_with(&["a person jumps"], &opts(12), &mut hooks).expect_err("cancelled");
    assert!(matches!(err, Error::Cancelled), "{err:?}");
    canceller.join().unwrap();
    // A cancelled token stops a request before it starts; reset, it runs.
    let err = e.generate_with(&["a person jumps"], &opts(12), &mut Hooks::cancellable(&token)).expect_err("still cancelled");
    assert!(matches!(err, Error::Cancelled));
    token.reset();
    assert_eq!(e.generate_with(&["a person jumps"], &opts(12), &mut Hooks::cancellable(&token)).unwrap().motions.len(), 2);
}

#[test]
fn warm_up_compiles_every_kernel_of_a_generation() {
    let mut e = engine();
    e.warm_up(2).unwrap();
    let before = e.backend.gpu.compiled_kernels().len();
    // Full length (every code position) and both rows.
    let full = GenerateOptions { sampling: SampleOptions { seed: 1, min_tokens: 50, max_tokens: None, ..Default::default() }, ..opts(1) };
    assert_eq!(e.generate(&["a person walks"], &full).unwrap().motions[0].codes.len(), 50);
    let after = e.backend.gpu.compiled_kernels();
    assert_eq!(after.len(), before, "kernels compiled after warm-up");
    // Batches of other sizes run other kernels; warm_up_rows compiles them for a set of sizes.
    let mut e = engine();
    let texts = ["a person walks", "a person waves", "a person sits", "a person runs", "a person kicks", "a person jumps"];
    e.warm_up_rows(&[1, 6]).unwrap();
    let before = e.backend.gpu.compiled_kernels().len();
    let one_each = GenerateOptions { samples: 1, ..opts(6) };
    e.generate(&texts, &one_each).unwrap();
    e.generate(&texts[..1], &one_each).unwrap();
    assert_eq!(e.backend.gpu.compiled_kernels().len(), before, "kernels compiled after warm_up_rows(&[1, 6])");
}

#[test]
fn errors_have_kinds_an_integrator_can_match() {
    use attt2m::engine::EngineOptions;
    use attt2m::ErrorKind;
    let dir = std::env::temp_dir().join(format!("attt2m-kinds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let open = |p: &std::path::Path, o: &EngineOptions| Engine::open(p, o).err().map(|e| (e.kind(), e.to_string()));
    let d = EngineOptions::default();
    let missing = dir.join("missing.safetensors");
    let (k, m) = open(&missing, &d).unwrap();
    assert_eq!(k, ErrorKind::NotFound, "{m}");
    assert!(m.contains("missing.safetensors"), "{m}");
    let garbage = dir.join("garbage.safetensors");
    std::fs::write(&garbage, [7u8; 100]).unwrap();
    assert_eq!(open(&garbage, &d).unwrap().0, ErrorKind::CorruptFile);
    let pth = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official/vqvae_t2m.pth");
    assert_eq!(open(pth.as_ref(), &d).unwrap().0, ErrorKind::NotABundle);
    let clip = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official/clip_text.weights.safetensors");
    assert_eq!(open(clip.as_ref(), &d).unwrap().0, ErrorKind::NotABundle);
    let tok = dir.join("tokenizer.json");
    std::fs::write(&tok, "{\"model\": 1}").unwrap();
    let bundle = dir.join("bundle.safetensors");
    let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 6, true);
    attt2m::io::weights::write_safetensors(&bundle, &t, &m).unwrap();
    let (k, m) = open(&bundle, &EngineOptions { tokenizer: Some(tok), ..Default::default() }).unwrap();
    assert_eq!(k, ErrorKind::BadTokenizer, "{m}");
    let mut e = Engine::open(&bundle, &d).unwrap();
    let bad = GenerateOptions { sampling: SampleOptions { max_tokens: Some(0), ..Default::default() }, ..opts(1) };
    let err = e.generate(&["hi"], &bad).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::BadOption);
    assert!(matches!(err, Error::BadOption { option: "max_tokens", .. }), "{err:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_threads_generate_concurrently_on_one_model() {
    fn shareable<T: Send + Sync>() {}
    fn movable<T: Send>() {}
    shareable::<attt2m::engine::Model<GpuBackend>>();
    movable::<Engine<GpuBackend>>();
    let e = engine();
    let model = e.model().clone();
    let texts = [["a person walks", "a person sits"], ["a person kicks", "a person waves"]];
    // Each thread alone first (one context after the other), then both at once.
    let alone: Vec<Vec<Vec<u32>>> =
        texts.iter().map(|t| model.context().generate(t, &opts(1)).unwrap().motions.into_iter().map(|m| m.codes).collect()).collect();
    let weights = e.backend.gpu.clone();
    let threads: Vec<_> = texts
        .iter()
        .map(|t| {
            let mut ctx = model.context();
            let t = *t;
            std::thread::spawn(move || (0..3).map(|_| ctx.generate(&t, &opts(1)).unwrap().motions.into_iter().map(|m| m.codes).collect::<Vec<_>>()).collect::<Vec<_>>())
        })
        .collect();
    for (th, want) in threads.into_iter().zip(&alone) {
        for got in th.join().unwrap() {
            assert_eq!(&got, want);
        }
    }
    // One device and one upload of the weights for all contexts.
    assert!(Arc::ptr_eq(&weights, &model.context().backend.gpu));
}

#[test]
fn a_motion_depends_on_its_prompt_and_options_not_on_its_batch_row() {
    use attt2m::engine::{Length, PromptOptions};
    let mut e = engine();
    let o = GenerateOptions { sampling: SampleOptions { seed: 11, ..Default::default() }, samples: 2, ..Default::default() };
    let alone = e.generate(&["a person walks"], &o).unwrap();
    // The same prompt and seed at rows 2-3 of a batch (after another prompt) and at rows 0-1.
    let batch = e.generate(&["a person sits down", "a person walks"], &o).unwrap();
    let codes = |g: &attt2m::engine::Generation| g.motions.iter().map(|m| m.codes.clone()).collect::<Vec<_>>();
    assert_eq!(codes(&batch)[2..], codes(&alone)[..]);
    let batch = e.generate(&["a person walks", "a person sits down"], &o).unwrap();
    assert_eq!(codes(&batch)[..2], codes(&alone)[..]);
    // Per-prompt options: seed, temperature, exact lengths in seconds, frames and codes.
    let per = vec![
        PromptOptions { length: Some(Length::Seconds(2.0)), ..Default::default() },
        PromptOptions { seed: Some(5), temperature: Some(0.8), top_k: Some(10), length: Some(Length::Frames(37)), ..Default::default() },
        PromptOptions { greedy: Some(true), length: Some(Length::Codes(3)), ..Default::default() },
    ];
    let texts = ["a person walks", "a person jumps", "a person waves"];
    let g = e.generate(&texts, &GenerateOptions { per_prompt: per.clone(), ..o.clone() }).unwrap();
    let lens: Vec<usize> = g.motions.iter().map(|m| m.codes.len()).collect();
    // 2 s at 20 fps = 40 frames = 10 codes; 37 frames = 9 codes; 3 codes; two samples each.
    assert_eq!(lens, vec![10, 10, 9, 9, 3, 3]);
    assert_eq!(g.motions[4].codes, g.motions[5].codes, "greedy samples agree");
    // Prompt 1 alone with its options gives the same motions.
    let one = e.generate(&texts[1..2], &GenerateOptions { per_prompt: per[1..2].to_vec(), ..o.clone() }).unwrap();
    assert_eq!(codes(&one)[..], codes(&g)[2..4]);
    // Options the model cannot honour name the option.
    for bad in [Length::Seconds(0.0), Length::Codes(0), Length::Frames(100000)] {
        let p = vec![PromptOptions { length: Some(bad), ..Default::default() }];
        let err = e.generate(&texts[..1], &GenerateOptions { per_prompt: p, ..o.clone() }).unwrap_err();
        assert!(matches!(err, Error::BadOption { option: "length", .. }), "{bad:?}: {err:?}");
    }
    let err = e.generate(&texts, &GenerateOptions { per_prompt: per[..1].to_vec(), ..o.clone() }).unwrap_err();
    assert!(matches!(err, Error::BadOption { option: "per_prompt", .. }), "{err:?}");
}

#[test]
fn an_application_device_and_runtime_options_instead_of_environment_variables() {
    use attt2m::gpu::{AdapterFilter, BackendKind, DeviceKind, RuntimeOptions};
    use attt2m::wgpu;
    let store = {
        let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 6, true);
        WeightStore::from_parts("synthetic", t, m)
    };
    let codes = |gpu: Gpu| {
        let mut e = Engine::load(GpuBackend::new(Arc::new(gpu), WeightDType::F32), &store, ClipTokenizer::embedded().unwrap()).unwrap();
        e.generate(&["a person walks"], &opts(1)).unwrap().motions.into_iter().map(|m| m.codes).collect::<Vec<_>>()
    };
    let want = codes(Gpu::with_options(&RuntimeOptions::default()).unwrap());
    // The application's own instance, adapter, device and queue.
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).unwrap();
    let desc = wgpu::DeviceDescriptor {
        label: Some("the application's device"),
        required_features: adapter.features() & (wgpu::Features::SUBGROUP | wgpu::Features::SHADER_INT64),
        required_limits: adapter.limits(),
        ..Default::default()
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&desc)).unwrap();
    // The application's own error handler, which the engine must leave in place.
    let seen = Arc::new(Mutex::new(Vec::<String>::new()));
    let s2 = seen.clone();
    device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| s2.lock().unwrap().push(e.to_string())));
    let app_device = device.clone();
    let gpu = Arc::new(Gpu::from_device(device, queue, adapter.get_info(), &RuntimeOptions::default()).unwrap());
    let mut e = Engine::load(GpuBackend::new(gpu.clone(), WeightDType::F32), &store, ClipTokenizer::embedded().unwrap()).unwrap();
    let run = |e: &mut Engine<GpuBackend>| e.generate(&["a person walks"], &opts(1)).map(|g| g.motions.into_iter().map(|m| m.codes).collect::<Vec<_>>());
    assert_eq!(run(&mut e).unwrap(), want, "the same motions on the application's device");
    // An error of the application's own on the shared device: its handler hears it, and the
    // model, and a new context, go on working.
    let _bad = app_device.create_buffer(&wgpu::BufferDescriptor { label: Some("the application's mistake"), size: 16, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::MAP_WRITE, mapped_at_creation: false });
    let _ = app_device.poll(wgpu::PollType::Poll);
    assert_eq!(seen.lock().unwrap().len(), 1, "the application's handler is called for its own error");
    assert_eq!(run(&mut e).unwrap(), want, "an application error does not poison the engine");
    assert_eq!(run(&mut e.context()).unwrap(), want);
    assert_eq!(seen.lock().unwrap().len(), 1, "nothing of the engine's reaches the application's handler");
    drop(e);
    // A device created with the default limits is enough (the kernels fit them); the required
    // features and limits are stated.
    assert!(attt2m::gpu::required_limits().check_limits(&wgpu::Limits::default()), "default limits cover the kernels");
    let small = wgpu::Limits { max_storage_buffers_per_shader_stage: 4, ..wgpu::Limits::default() };
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor { required_limits: small, ..Default::default() })).unwrap();
    let err = Gpu::from_device(device, queue, adapter.get_info(), &RuntimeOptions::default()).err().expect("below the required limits");
    assert!(err.to_string().contains("max_storage_buffers_per_shader_stage") && err.to_string().contains("required_limits"), "{err}");
    assert!(attt2m::gpu::required_features().contains(wgpu::Features::SUBGROUP));
    // Adapter selection by backend, device type and index; an impossible one is NoAdapter.
    let by = |f: AdapterFilter| Gpu::with_options(&RuntimeOptions { adapter: f, ..RuntimeOptions::default() });
    let g = by(AdapterFilter { backend: Some(BackendKind::Vulkan), device_type: Some(DeviceKind::Cpu), index: Some(0), ..Default::default() }).unwrap();
    assert_eq!(g.info.backend, wgpu::Backend::Vulkan);
    let err = by(AdapterFilter { backend: Some(BackendKind::Metal), ..Default::default() }).err().unwrap();
    assert_eq!(err.kind(), attt2m::ErrorKind::NoAdapter, "{err}");
    assert!(err.to_string().contains("Metal"), "{err}");
    assert!(by(AdapterFilter { index: Some(99), ..Default::default() }).is_err());
    // Knobs are fields: no subgroups means the portable kernels, and the same motions.
    let plain = Gpu::with_options(&RuntimeOptions { subgroups: false, ..RuntimeOptions::default() }).unwrap();
    assert_eq!((plain.lanes, plain.subgroup_ops), (0, false));
    assert_eq!(codes(plain), want);
}

/// `Model::open_with` reports the load (MB read, in order) and stops when the hooks say so;
/// opening holds the weights' pages a tensor at a time (io::weights tests the pages).
#[test]
fn the_open_reports_its_progress_and_can_be_cancelled() {
    use attt2m::engine::{EngineOptions, Model};
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("open-progress.safetensors");
    let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 5, true);
    attt2m::io::weights::write_safetensors(&path, &t, &m).unwrap();
    let seen = Mutex::new(Vec::new());
    let mut hooks = Hooks::progress(|p| {
        seen.lock().unwrap().push((p.phase, p.step, p.max_steps));
        true
    });
    Model::open_with(&path, &EngineOptions::default(), &mut hooks).unwrap();
    drop(hooks);
    let seen = seen.into_inner().unwrap();
    assert!(seen.len() > 3 && seen.iter().all(|s| s.0 == Phase::Load) && seen.windows(2).all(|w| w[0].1 <= w[1].1), "{seen:?}");
    let token = CancelToken::new();
    token.cancel();
    let err = Model::open_with(&path, &EngineOptions::default(), &mut Hooks::cancellable(&token)).err().expect("cancelled before it starts");
    assert!(matches!(err, Error::Cancelled), "{err:?}");
    let err = Model::open_with(&path, &EngineOptions::default(), &mut Hooks::progress(|p| p.step < 2)).err().expect("cancelled while loading");
    assert!(matches!(err, Error::Cancelled), "{err:?}");
    std::fs::remove_file(&path).unwrap();
}
