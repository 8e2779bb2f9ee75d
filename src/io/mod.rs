//! Files in and out: weights, checkpoints, tokenizer, motion exports.


use crate::error::{Error, Result};
use std::path::Path;

/// Fails unless `path` is a regular file (a directory, FIFO or device is named as such: reading a
/// FIFO would block forever).
pub fn regular_file(path: &Path) -> Result<()> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return Err(Error::format(path, "is a directory, not a file"));
    }
    if !meta.is_file() {
        return Err(Error::format(path, "is not a regular file (a FIFO, socket or device); give a file"));
    }
    Ok(())
}

/// Opens an input file (a regular one, [`regular_file`]).
pub fn open_file(path: &Path) -> Result<std::fs::File> {
    regular_file(path)?;
    std::fs::File::open(path).map_err(|e| Error::io(path, e))
}

/// Reads an input file (a regular one, [`regular_file`]).
pub fn read_file(path: &Path) -> Result<Vec<u8>> {
    regular_file(path)?;
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Reads an input text file (a regular one, UTF-8).
pub fn read_text(path: &Path) -> Result<String> {
    String::from_utf8(read_file(path)?).map_err(|e| Error::format(path, format!("not UTF-8 text: {e}")))
}

pub use output::{check_destination, staged, write_atomic};

#[cfg(feature = "gif")]
pub mod attention_map;
pub mod bundle;
#[cfg(feature = "pth")]
pub mod checkpoint;
#[cfg(feature = "pth")]
pub mod convert;
#[cfg(feature = "pth")]
pub mod evaluator;
pub mod finite;
pub mod glove;
pub mod motion;
pub mod npy;
pub mod output;
pub mod pickle;
pub mod schema;
pub mod synth;
pub mod tokenizer;
pub mod validate;
pub mod weights;
