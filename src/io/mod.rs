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

/// The largest JSON or other text input read whole (codes of a 10^7-code motion are ~70 MB).
pub const MAX_TEXT_INPUT: u64 = 256 << 20;

/// Reads an input text file (a regular one of at most [`MAX_TEXT_INPUT`] bytes, UTF-8).
pub fn read_text(path: &Path) -> Result<String> {
    regular_file(path)?;
    let len = std::fs::metadata(path).map_err(|e| Error::io(path, e))?.len();
    if len > MAX_TEXT_INPUT {
        return Err(Error::format(path, format!("is {len} bytes; a text or JSON input may be at most {} MiB", MAX_TEXT_INPUT >> 20)));
    }
    String::from_utf8(read_file(path)?).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        Error::format(path, format!("not UTF-8 text (a binary file? byte {at} is not UTF-8); a text or JSON file was expected"))
    })
}

/// The largest prompts or script file read (10^5 prompts of CLIP's length are ~30 MB).
pub const MAX_TEXT_FILE: u64 = 64 << 20;

/// The lines of a prompts or script file: at most [`MAX_TEXT_FILE`] bytes (checked before
/// reading), UTF-8, a leading byte-order mark dropped, `\n`, `\r\n` and lone `\r` all ending a
/// line, each trimmed; a NUL byte is an error naming its line. Returns (line number, text) for the
/// lines that are not blank.
pub fn text_lines(path: &Path) -> Result<Vec<(usize, String)>> {
    regular_file(path)?;
    let len = std::fs::metadata(path).map_err(|e| Error::io(path, e))?.len();
    if len > MAX_TEXT_FILE {
        return Err(Error::format(path, format!("is {len} bytes; a prompts or script file may be at most {} MiB (split it)", MAX_TEXT_FILE >> 20)));
    }
    let text = read_text(path)?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let mut out = Vec::new();
    for (i, line) in text.split('\n').flat_map(|l| l.split('\r')).enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        if line.contains('\0') {
            return Err(Error::format(path, format!("line {} holds a NUL byte; a text file was expected", i + 1)));
        }
        out.push((i + 1, line.trim().to_string()));
    }
    Ok(out)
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
pub mod mapping;
pub mod motion;
pub mod npy;
pub mod output;
pub mod pickle;
pub mod schema;
pub mod synth;
pub mod tokenizer;
pub mod validate;
pub mod weights;
