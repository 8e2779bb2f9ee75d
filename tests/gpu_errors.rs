//! Device failures are typed errors, never panics: a lost device ([`Error::DeviceLost`]) and an
//! allocation the device cannot give ([`Error::OutOfMemory`]), on lavapipe.

use attt2m::backend::GpuBackend;
use attt2m::engine::{Engine, GenerateOptions};
use attt2m::gpu::{Gpu, WeightDType};
use attt2m::io::tokenizer::ClipTokenizer;
use attt2m::io::weights::WeightStore;
use attt2m::model::sampler::SampleOptions;
use attt2m::Error;
use std::sync::Arc;

fn small_bundle() -> WeightStore {
    let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 3, true);
    WeightStore::from_parts("synthetic", t, m)
}

#[test]
fn a_lost_device_is_device_lost_and_no_panic() {
    let store = small_bundle();
    let gpu = Arc::new(Gpu::new(None).unwrap());
    let mut e = Engine::load(GpuBackend::new(gpu.clone(), WeightDType::F32), &store, ClipTokenizer::embedded().unwrap()).unwrap();
    let opts = GenerateOptions { sampling: SampleOptions { greedy: true, max_tokens: Some(4), ..Default::default() }, samples: 1, ..Default::default() };
    e.generate(&["a person walks"], &opts).unwrap();
    gpu.device.destroy();
    let err = e.generate(&["a person walks"], &opts).expect_err("a destroyed device cannot generate");
    assert!(matches!(err, Error::DeviceLost(_)), "{err:?}");
    assert!(err.to_string().contains("device lost"), "{err}");
}

/// `attt2m generate` under an address-space limit (`ulimit -v`, so lavapipe's allocations fail
/// as a GPU's would, instead of the whole host's memory being used up).
fn generate_limited(dir: &std::path::Path, bundle: &std::path::Path, extra: &str) -> std::process::Output {
    let bin = env!("CARGO_BIN_EXE_attt2m");
    let cmd = format!(
        "ulimit -v 1100000 && exec '{bin}' generate --weights '{}' --text 'a person walks' --samples 1024 --quiet --out '{}' {extra}",
        bundle.display(),
        dir.join("m.npy").display()
    );
    std::process::Command::new("sh").args(["-c", &cmd]).output().unwrap()
}

#[test]
fn a_batch_beyond_device_memory_is_out_of_memory_and_the_default_batch_fits() {
    let dir = std::env::temp_dir().join(format!("attt2m-oom-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bundle = dir.join("small.safetensors");
    let store = small_bundle();
    attt2m::io::weights::write_safetensors(&bundle, &store.tensors, &store.metadata).unwrap();
    let out_dir = dir.join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    // 1024 motions in one batch: an allocation fails; a clear error, exit 1, no file written.
    let o = generate_limited(&out_dir, &bundle, "--batch-size 1024");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("out of device memory") && err.contains("--batch-size"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(std::fs::read_dir(&out_dir).unwrap().count(), 0, "nothing is written");
    // The default batch size is sized from the memory left: the same request succeeds.
    let o = generate_limited(&out_dir, &bundle, "");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(&out_dir).unwrap().count(), 1024);
    let _ = std::fs::remove_dir_all(&dir);
}

/// On an application's device (no handler of ours installed) a lost device is still
/// `DeviceLost`, not a generic GPU error, and no panic.
#[test]
fn a_lost_application_device_is_device_lost() {
    let store = small_bundle();
    let instance = attt2m::wgpu::Instance::new(attt2m::wgpu::InstanceDescriptor::new_without_display_handle());
    let adapter = pollster::block_on(instance.request_adapter(&Default::default())).unwrap();
    let (device, queue) = pollster::block_on(adapter.request_device(&attt2m::wgpu::DeviceDescriptor { required_limits: adapter.limits(), ..Default::default() })).unwrap();
    let gpu = Arc::new(Gpu::from_device(device.clone(), queue, adapter.get_info(), &Default::default()).unwrap());
    let mut e = Engine::load(GpuBackend::new(gpu.clone(), WeightDType::F32), &store, ClipTokenizer::embedded().unwrap()).unwrap();
    let opts = GenerateOptions { sampling: SampleOptions { greedy: true, max_tokens: Some(4), ..Default::default() }, samples: 1, ..Default::default() };
    e.generate(&["a person walks"], &opts).unwrap();
    device.destroy();
    let err = e.generate(&["a person walks"], &opts).expect_err("a destroyed device cannot generate");
    assert!(matches!(err, Error::DeviceLost(_)), "{err:?}");
}
