//! CLIP's text tokenizer: `clip.tokenize(text, truncate=True)` on top of the `tokenizers` crate.
//!
//! The embedded `assets/clip_tokenizer.json` is CLIP's byte-level BPE (see `assets/NOTICE.md`).
//! Its post-processor (RobertaProcessing) would add SOT/EOT itself, so we encode *without*
//! special tokens and add them here: that gives the same ids for any HuggingFace CLIP
//! `tokenizer.json`, whichever post-processor it carries.

use crate::error::{Error, Result};
use std::path::Path;

/// Token rows are this long, as in `clip.tokenize`'s default `context_length`.
pub const CONTEXT: usize = 77;
/// `<|startoftext|>` in CLIP's vocabulary.
pub const SOT: u32 = 49406;
/// `<|endoftext|>` in CLIP's vocabulary (the largest id, found by argmax).
pub const EOT: u32 = 49407;

static EMBEDDED: &[u8] = include_bytes!("../../assets/clip_tokenizer.json");

/// A CLIP tokenizer producing 77-long, zero-padded id rows.
pub struct ClipTokenizer {
    inner: tokenizers::Tokenizer,
    sot: u32,
    eot: u32,
    /// Byte-level alphabet back to bytes (for readable token labels).
    unbyte: std::collections::HashMap<char, u8>,
}

impl ClipTokenizer {
    /// The tokenizer shipped with the engine (CLIP's BPE vocabulary).
    pub fn embedded() -> Result<Self> {
        Self::from_bytes(Path::new("<embedded clip_tokenizer.json>"), EMBEDDED)
    }

    /// A HuggingFace `tokenizer.json` file (e.g. from `openai/clip-vit-base-patch32`).
    pub fn from_file(path: &Path) -> Result<Self> {
        let bytes = crate::io::read_file(path)?;
        Self::from_bytes(path, &bytes)
    }

    /// Parses `tokenizer.json` bytes; `path` is only used in error messages.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self> {
        let mut inner = tokenizers::Tokenizer::from_bytes(bytes)
            .map_err(|e| Error::Tokenizer { path: path.into(), msg: format!("not a HuggingFace tokenizer.json: {e}") })?;
        // Padding/truncation are ours (to 77, EOT kept last); a file's own settings would fight them.
        inner.with_padding(None);
        inner
            .with_truncation(None)
            .map_err(|e| Error::Tokenizer { path: path.into(), msg: format!("cannot disable truncation: {e}") })?;
        let special = |name: &str, default: u32| inner.token_to_id(name).unwrap_or(default);
        let (sot, eot) = (special("<|startoftext|>", SOT), special("<|endoftext|>", EOT));
        Ok(ClipTokenizer { inner, sot, eot, unbyte: byte_alphabet_inverse() })
    }

    /// `clip.tokenize(text, truncate=True)`: `[SOT] + ids + [EOT]` zero-padded to 77, or cut to
    /// 77 with EOT last. The flag says whether the text was cut.
    pub fn encode(&self, text: &str) -> Result<(Vec<u32>, bool)> {
        let enc = self
            .inner
            .encode(text, false)
            .map_err(|e| Error::invalid(format!("cannot tokenize {:?}: {e}", preview(text))))?;
        let mut ids = Vec::with_capacity(CONTEXT);
        ids.push(self.sot);
        ids.extend_from_slice(enc.get_ids());
        ids.push(self.eot);
        let truncated = ids.len() > CONTEXT;
        if truncated {
            ids.truncate(CONTEXT);
            ids[CONTEXT - 1] = self.eot;
        }
        ids.resize(CONTEXT, 0);
        Ok((ids, truncated))
    }

    /// Readable token labels for attention maps: the BPE piece as text, `</w>` dropped, SOT/EOT
    /// as `<sot>`/`<eot>`, and `""` for the padding after the first EOT.
    pub fn token_strings(&self, ids: &[u32]) -> Vec<String> {
        let mut past_eot = false;
        ids.iter()
            .map(|&id| {
                if past_eot {
                    return String::new();
                }
                if id == self.eot {
                    past_eot = true;
                    return "<eot>".into();
                }
                if id == self.sot {
                    return "<sot>".into();
                }
                match self.inner.id_to_token(id) {
                    Some(piece) => self.piece_text(&piece),
                    None => format!("<{id}>"),
                }
            })
            .collect()
    }

    /// Undoes the byte-level alphabet of a BPE piece.
    fn piece_text(&self, piece: &str) -> String {
        let piece = piece.strip_suffix("</w>").unwrap_or(piece);
        let bytes: Option<Vec<u8>> = piece.chars().map(|c| self.unbyte.get(&c).copied()).collect();
        match bytes {
            Some(b) => String::from_utf8_lossy(&b).into_owned(),
            None => piece.to_string(),
        }
    }
}

/// The first characters of a text, for error messages.
fn preview(text: &str) -> String {
    text.chars().take(40).collect()
}

/// Inverse of GPT-2/CLIP's `bytes_to_unicode`: printable bytes stand for themselves, the other
/// bytes were moved to U+0100 onwards in byte order.
fn byte_alphabet_inverse() -> std::collections::HashMap<char, u8> {
    let printable = |b: u8| (b'!'..=b'~').contains(&b) || (0xA1..=0xAC).contains(&b) || (0xAE..=0xFF).contains(&b);
    let mut map = std::collections::HashMap::with_capacity(256);
    let mut moved = 0u32;
    for b in 0..=255u8 {
        let c = if printable(b) {
            char::from(b)
        } else {
            moved += 1;
            char::from_u32(255 + moved).expect("below U+0200")
        };
        map.insert(c, b);
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_alphabet_is_a_bijection() {
        let m = byte_alphabet_inverse();
        assert_eq!(m.len(), 256);
        assert_eq!(m[&'a'], b'a');
        assert_eq!(m[&'\u{100}'], 0);
        assert_eq!(m[&'\u{120}'], b' ');
    }
}
