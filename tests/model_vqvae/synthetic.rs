//! Synthetic weights of the released VQ-VAE configuration: every `vqvae.*` key and shape of
//! `state_dict_keys.txt`, filled by [`attt2m::Rng`] like torch's default init (uniform in
//! ±1/sqrt(fan_in)), LayerNorms near identity, the sinusoidal `pe` buffer recomputed.

use attt2m::io::weights::{StoredTensor, WeightStore};
use attt2m::model::vqvae::bpst::sinusoid;
use attt2m::Rng;
use std::collections::BTreeMap;
use std::path::Path;

/// `(name, shape)` of every VQ-VAE tensor listed in `keys_file`.
pub fn vq_shapes(keys_file: &Path) -> Vec<(String, Vec<usize>)> {
    let text = std::fs::read_to_string(keys_file).unwrap_or_else(|e| panic!("{}: {e}", keys_file.display()));
    text.lines()
        .filter(|l| l.starts_with("vqvae."))
        .map(|l| {
            let (name, rest) = l.split_once(' ').expect("key shape dtype");
            let inner = &rest[rest.find('(').unwrap() + 1..rest.find(')').unwrap()];
            let shape = inner.split(',').filter(|s| !s.trim().is_empty()).map(|s| s.trim().parse().unwrap()).collect();
            (name.to_string(), shape)
        })
        .collect()
}

/// A store with the released shapes and seeded values.
pub fn released_vq(keys_file: &Path, seed: u64) -> WeightStore {
    let mut rng = Rng::new(seed);
    let mut tensors = BTreeMap::new();
    for (name, shape) in vq_shapes(keys_file) {
        let n: usize = shape.iter().product();
        let values = if name.ends_with(".pe") {
            sinusoid(shape[0], shape[2]).data
        } else if name.contains("norm") && name.ends_with(".weight") {
            (0..n).map(|_| 1.0 + rng.range(-0.1, 0.1)).collect()
        } else if name.ends_with("codebook") || name.ends_with("parameter_part") {
            rng.vec(n, 0.5)
        } else {
            // fan_in of the layer this tensor belongs to (a bias uses its weight's).
            let fan_in = if name.ends_with("bias") { None } else { Some(shape[1..].iter().product::<usize>().max(1)) };
            let fan = fan_in.unwrap_or(64);
            rng.vec(n, 1.0 / (fan as f32).sqrt())
        };
        tensors.insert(name, StoredTensor::from_f32(&shape, &values));
    }
    assert_eq!(tensors.len(), 103, "the released VQ-VAE has 103 tensors");
    WeightStore::from_parts("synthetic-released-vqvae", tensors, BTreeMap::new())
}
