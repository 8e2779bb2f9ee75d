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

/// Writes `bytes` to `path` atomically: a temporary file beside it, then a rename, so a failure
/// never leaves a half-written output.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::invalid(format!("{}: not a file path", path.display())))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

pub mod attention_map;
pub mod bundle;
pub mod checkpoint;
pub mod convert;
pub mod finite;
pub mod motion;
pub mod npy;
pub mod pickle;
pub mod schema;
pub mod synth;
pub mod tokenizer;
pub mod validate;
pub mod weights;
