//! Bad weights and bad inputs give clear errors naming what is wrong, never panics.

use crate::harness::{cpu, gpu_backend, lock};
use crate::open;
use attt2m::gpu::WeightDType;
use attt2m::io::weights::StoredTensor;
use attt2m::model::vqvae::VqVae;
use attt2m::{Rng, Tensor};

fn t2m() -> attt2m::io::weights::WeightStore {
    open("official/vqvae_t2m.weights.safetensors")
}

fn err<T>(r: attt2m::Result<T>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn missing_tensor_is_named() {
    let mut s = t2m();
    s.tensors.remove("vqvae.decoder.model.2.0.model.1.conv2.bias");
    let e = err(VqVae::load(&mut cpu(), &s));
    assert!(e.contains("vqvae.decoder.model.2.0.model.1.conv2.bias"), "{e}");
    let mut s = t2m();
    s.tensors.remove("vqvae.quantizer.codebook");
    let e = err(VqVae::load(&mut cpu(), &s));
    assert!(e.contains("codebook"), "{e}");
}

#[test]
fn misshaped_tensor_names_the_expected_shape() {
    let mut s = t2m();
    s.tensors.insert(
        "vqvae.encoder.spatial_transformer.spatialTransEncoder.layers.1.linear2.weight".into(),
        StoredTensor::from_f32(&[128, 511], &vec![0.0; 128 * 511]),
    );
    let e = err(VqVae::load(&mut cpu(), &s));
    assert!(e.contains("layers.1.linear2.weight") && e.contains("[128, 512]") && e.contains("[128, 511]"), "{e}");
    let mut s = t2m();
    s.tensors.insert("vqvae.encoder.model.3.0.weight".into(), StoredTensor::from_f32(&[64, 64, 3], &vec![0.0; 64 * 64 * 3]));
    let e = err(VqVae::load(&mut cpu(), &s));
    assert!(e.contains("vqvae.encoder.model.3.0.weight"), "{e}");
}

#[test]
fn unknown_channel_count_is_refused() {
    let mut s = t2m();
    s.tensors.insert("vqvae.decoder.model.6.weight".into(), StoredTensor::from_f32(&[100, 64, 3], &vec![0.0; 100 * 64 * 3]));
    let e = err(VqVae::load(&mut cpu(), &s));
    assert!(e.contains("100") && e.contains("263"), "{e}");
}

#[test]
fn bad_motion_is_refused_on_both_backends() {
    let s = t2m();
    let mut c = cpu();
    let vq = VqVae::load(&mut c, &s).unwrap();
    let mut rng = Rng::new(1);
    // KIT features into the HumanML3D model.
    let e = err(vq.encode(&mut c, &rng.tensor(&[16, 251], 1.0)));
    assert!(e.contains("251") && e.contains("263"), "{e}");
    // Too short for one code.
    let e = err(vq.encode(&mut c, &rng.tensor(&[3, 263], 1.0)));
    assert!(e.contains("3 frames") && e.contains("at least 4"), "{e}");
    assert_eq!(vq.encode(&mut c, &rng.tensor(&[4, 263], 1.0)).unwrap().len(), 1);
    assert_eq!(vq.encode(&mut c, &rng.tensor(&[7, 263], 1.0)).unwrap().len(), 1, "7 frames floor to one code");
    // Non-finite values, located.
    let mut m = rng.tensor(&[8, 263], 1.0);
    m.data[5 * 263 + 17] = f32::NAN;
    let e = err(vq.encode(&mut c, &m));
    assert!(e.contains("frame 5") && e.contains("channel 17"), "{e}");
    m.data[5 * 263 + 17] = f32::INFINITY;
    assert!(err(vq.reconstruct(&mut c, &m)).contains("non-finite"));
    // Wrong rank.
    let e = err(vq.encode(&mut c, &Tensor::zeros(&[2, 8, 263])));
    assert!(e.contains("(T, 263)"), "{e}");
    let _g = lock();
    let mut g = gpu_backend(WeightDType::F32);
    let vqg = VqVae::load(&mut g, &s).unwrap();
    assert!(err(vqg.encode(&mut g, &rng.tensor(&[16, 251], 1.0))).contains("251"));
    assert!(err(vqg.encode_parts(&mut g, &rng.tensor(&[2, 263], 1.0))).contains("at least 4"));
}

#[test]
fn bad_codes_are_refused() {
    let s = t2m();
    let mut c = cpu();
    let vq = VqVae::load(&mut c, &s).unwrap();
    let e = err(vq.decode(&mut c, &[]));
    assert!(e.contains("empty"), "{e}");
    let e = err(vq.decode(&mut c, &[1, 2, 64]));
    assert!(e.contains("code 64") && e.contains("position 2") && e.contains("64 codes"), "{e}");
    let e = err(vq.decode_batch(&mut c, &[vec![1], vec![0, 99]]));
    assert!(e.contains("sequence 1") && e.contains("99"), "{e}");
    assert!(vq.decode_batch(&mut c, &[]).unwrap().is_empty());
}
