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
    meta.insert("format".to_string(), "t2m-evaluator".to_string());
    Ok(WeightStore::from_parts(path, tensors, meta))
}
