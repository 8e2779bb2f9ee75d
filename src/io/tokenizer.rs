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

    /// The end-of-text id (what follows a text's last token).
    pub fn eot(&self) -> u32 {
        self.eot
    }

    /// `clip.tokenize(text, truncate=True)`: `[SOT] + ids + [EOT]` zero-padded to 77, or cut to
    /// 77 with EOT last. The flag says whether the text was cut.
    pub fn encode(&self, text: &str) -> Result<(Vec<u32>, bool)> {
        let (head, cut) = text_head(text);
        let enc = self
            .inner
            .encode(head.as_ref(), false)
            .map_err(|e| Error::invalid(format!("cannot tokenize {:?}: {e}", preview(text))))?;
        let mut ids = Vec::with_capacity(CONTEXT);
        ids.push(self.sot);
        ids.extend_from_slice(enc.get_ids());
        ids.push(self.eot);
        let truncated = ids.len() > CONTEXT || cut;
        if ids.len() > CONTEXT {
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
/// Whether `text` can be a prompt (the engine's and the command line's entry points ask; the
/// tokenizer itself takes any text, as CLIP does): not empty or only whitespace, no control
/// characters but whitespace. Else what is wrong with it.
pub fn check_text(text: &str) -> std::result::Result<(), String> {
    if text.trim().is_empty() {
        return Err("is empty (or only whitespace): describe the motion".into());
    }
    if let Some(c) = text.chars().find(|c| c.is_control() && !c.is_whitespace()) {
        return Err(format!("holds the control character U+{:04X}: give plain text", c as u32));
    }
    Ok(())
}

/// The first 40 characters of `text`, with `…` where there were more (for messages).
pub fn preview(text: &str) -> String {
    let mut p: String = text.chars().take(40).collect();
    if p.len() < text.len() {
        p.push('…');
    }
    p
}

/// Bytes of a text that are tokenized at most ([`ClipTokenizer::encode`]): the first 77 tokens
/// come from well within them (no CLIP token is more than a few dozen bytes), so a longer text is
/// cut before BPE, whose cost and memory grow with the text (a 100 MB line took 8 GB).
pub const MAX_TEXT_BYTES: usize = 16 << 10;

/// `text` with whitespace runs collapsed to one space and leading whitespace dropped (what CLIP's
/// `whitespace_clean` does before tokenizing, so the tokens are the same), cut after
/// [`MAX_TEXT_BYTES`]; and whether it was cut.
fn text_head(text: &str) -> (std::borrow::Cow<'_, str>, bool) {
    if text.len() <= MAX_TEXT_BYTES {
        return (std::borrow::Cow::Borrowed(text), false);
    }
    let mut out = String::with_capacity(MAX_TEXT_BYTES + 4);
    let mut space = true;
    for c in text.chars() {
        if c.is_whitespace() {
            if !space {
                out.push(' ');
            }
            space = true;
            continue;
        }
        if out.len() + c.len_utf8() > MAX_TEXT_BYTES {
            return (std::borrow::Cow::Owned(out), true);
        }
        out.push(c);
        space = false;
    }
    (std::borrow::Cow::Owned(out), false)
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

    /// A text far past 77 tokens is cut before BPE with the same first 77 ids, whatever
    /// whitespace pads it; and it says so.
    #[test]
    fn long_texts_are_cut_before_bpe_with_the_same_ids() {
        let t = ClipTokenizer::embedded().unwrap();
        let words = "a person walks forward and then turns around quickly ".repeat(60);
        let padded = format!("{}{}", " \n\t".repeat(20_000), words.replace(' ', "   "));
        let huge = format!("{padded}{}", "x".repeat(50 << 20));
        let (want, cut) = t.encode(&words).unwrap();
        assert!(cut, "the plain text is past 77 tokens");
        for text in [&padded, &huge] {
            let t0 = std::time::Instant::now();
            let (got, cut) = t.encode(text).unwrap();
            assert_eq!(got, want);
            assert!(cut);
            assert!(t0.elapsed().as_secs() < 5, "{:?}", t0.elapsed());
        }
        assert_eq!(text_head("short  text").0, "short  text", "short texts go to the tokenizer as they are");
        assert_eq!(preview(&"y".repeat(100)).chars().count(), 41);
    }
}
