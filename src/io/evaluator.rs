//! The T2M evaluator checkpoint, `text_mot_match/model/finest.tar`: a `torch.save` zip of
//! `{'movement_encoder': state_dict, 'text_encoder': state_dict, 'motion_encoder': state_dict,
//! 'epoch': n, …}` (the released one also holds optimizer states, which are read as data and
//! left alone). It goes through the same allow-listed unpickler as every `.pth`
//! ([`crate::io::checkpoint`]): nothing in it is executed. A safetensors file with the tensors
//! under `movement_encoder.`, `text_encoder.` and `motion_encoder.` is accepted too.

use crate::error::{Error, Result};
use crate::io::checkpoint::load_checkpoint_bytes;
use crate::io::weights::WeightStore;
use std::collections::BTreeMap;
use std::path::Path;

pub use crate::io::bundle::EVALUATOR_FORMAT;

/// The three encoders' entries in the checkpoint, which are also the store's name prefixes.
pub const ENCODERS: [&str; 3] = ["movement_encoder", "text_encoder", "motion_encoder"];

/// Reads the evaluator's weights from `finest.tar` (or a safetensors file of the same tensors
/// under their prefixes) into one store named `movement_encoder.*`, `text_encoder.*`,
/// `motion_encoder.*`.
pub fn load_evaluator(path: &Path) -> Result<WeightStore> {
    let bytes = crate::io::read_file(path)?;
    if !bytes.starts_with(b"PK\x03\x04") {
        let store = WeightStore::from_bytes(path, &bytes).map_err(|e| match e {
            Error::Format { path, msg } => Error::format(path, format!("{msg} (expected the evaluator's finest.tar or a safetensors file of it)")),
            other => other,
        })?;
        for e in ENCODERS {
            if !store.tensors.keys().any(|k| k.starts_with(&format!("{e}."))) {
                return Err(Error::format(path, format!("no `{e}.*` tensors: not an evaluator (expected the T2M evaluator's finest.tar or a safetensors file of it)")));
            }
        }
        return Ok(store);
    }
    let mut tensors = BTreeMap::new();
    for e in ENCODERS {
        for (name, t) in load_checkpoint_bytes(path, &bytes, Some(e))? {
            tensors.insert(format!("{e}.{name}"), t);
        }
    }
    let mut meta = BTreeMap::new();
    meta.insert("format".to_string(), EVALUATOR_FORMAT.to_string());
    Ok(WeightStore::from_parts(path, tensors, meta))
}

/// Sizes of an evaluator checkpoint (`Comp_v6_KLD005/opt.txt` and the wrapper's constants).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EvaluatorSizes {
    /// Motion channels (the movement encoder takes all but 4).
    pub channels: usize,
    /// `dim_movement_enc_hidden`.
    pub movement_hidden: usize,
    /// `dim_movement_latent`.
    pub movement: usize,
    /// `dim_word`.
    pub word: usize,
    /// `dim_pos_ohot`.
    pub pos: usize,
    /// `dim_text_hidden`.
    pub text_hidden: usize,
    /// `dim_motion_hidden`.
    pub motion_hidden: usize,
    /// `dim_coemb_hidden`.
    pub embedding: usize,
}

impl EvaluatorSizes {
    /// The released evaluator's (HumanML3D 263 channels, KIT 251).
    pub fn released(channels: usize) -> Self {
        EvaluatorSizes { channels, movement_hidden: 512, movement: 512, word: 300, pos: 15, text_hidden: 512, motion_hidden: 1024, embedding: 512 }
    }

    /// Small sizes for tests (those of `tests/fixtures/evaluator`).
    pub fn small(channels: usize) -> Self {
        EvaluatorSizes { channels, movement_hidden: 32, movement: 32, word: 300, pos: 15, text_hidden: 24, motion_hidden: 48, embedding: 32 }
    }
}

/// An evaluator of `sizes` with seeded random weights (PyTorch's default init scale, uniform in
/// ±1/√fan_in; LayerNorms 1 and 0), under the names [`load_evaluator`] gives: for timing and
/// wiring, its embeddings mean nothing.
pub fn synthetic_evaluator(sizes: EvaluatorSizes, seed: u64) -> WeightStore {
    let mut tensors = BTreeMap::new();
    let mut rng = crate::Rng::new(seed);
    let mut put = |name: String, shape: &[usize], fan_in: usize| {
        let scale = 1.0 / (fan_in.max(1) as f32).sqrt();
        let t = rng.tensor(shape, scale);
        tensors.insert(name, crate::io::weights::StoredTensor::from_f32(shape, &t.data));
    };
    let s = sizes;
    let mv = "movement_encoder.";
    put(format!("{mv}main.0.weight"), &[s.movement_hidden, s.channels - 4, 4], 4 * (s.channels - 4));
    put(format!("{mv}main.0.bias"), &[s.movement_hidden], 4 * (s.channels - 4));
    put(format!("{mv}main.3.weight"), &[s.movement, s.movement_hidden, 4], 4 * s.movement_hidden);
    put(format!("{mv}main.3.bias"), &[s.movement], 4 * s.movement_hidden);
    put(format!("{mv}out_net.weight"), &[s.movement, s.movement], s.movement);
    put(format!("{mv}out_net.bias"), &[s.movement], s.movement);
    let co = |p: &str, input: usize, h: usize, put: &mut dyn FnMut(String, &[usize], usize)| {
        put(format!("{p}input_emb.weight"), &[h, input], input);
        put(format!("{p}input_emb.bias"), &[h], input);
        for sfx in ["", "_reverse"] {
            put(format!("{p}gru.weight_ih_l0{sfx}"), &[3 * h, h], h);
            put(format!("{p}gru.weight_hh_l0{sfx}"), &[3 * h, h], h);
            put(format!("{p}gru.bias_ih_l0{sfx}"), &[3 * h], h);
            put(format!("{p}gru.bias_hh_l0{sfx}"), &[3 * h], h);
        }
        put(format!("{p}hidden"), &[2, 1, h], 1);
        put(format!("{p}output_net.0.weight"), &[h, 2 * h], 2 * h);
        put(format!("{p}output_net.0.bias"), &[h], 2 * h);
        put(format!("{p}output_net.3.weight"), &[s.embedding, h], h);
        put(format!("{p}output_net.3.bias"), &[s.embedding], h);
    };
    co("text_encoder.", s.word, s.text_hidden, &mut put);
    co("motion_encoder.", s.movement, s.motion_hidden, &mut put);
    put("text_encoder.pos_emb.weight".into(), &[s.word, s.pos], s.pos);
    put("text_encoder.pos_emb.bias".into(), &[s.word], s.pos);
    for (p, h) in [("text_encoder.", s.text_hidden), ("motion_encoder.", s.motion_hidden)] {
        tensors.insert(format!("{p}output_net.1.weight"), crate::io::weights::StoredTensor::from_f32(&[h], &vec![1.0; h]));
        tensors.insert(format!("{p}output_net.1.bias"), crate::io::weights::StoredTensor::from_f32(&[h], &vec![0.0; h]));
    }
    let mut meta = BTreeMap::new();
    meta.insert("format".to_string(), EVALUATOR_FORMAT.to_string());
    meta.insert("synthetic".to_string(), format!("seed {seed}"));
    WeightStore::from_parts("synthetic evaluator", tensors, meta)
}
