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
