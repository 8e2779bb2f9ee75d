//! The test split in HumanML3D / KIT-ML layout, read and sampled as the official evaluation
//! loader does (`dataset/dataset_TM_eval.py`): `test.txt`, `new_joint_vecs/ID.npy` (T × C raw
//! features), `texts/ID.txt` (lines `caption#word/POS …#from#to`). Motions outside the length
//! limits are dropped, captions with time tags become sub-clips of their own; each draw picks a
//! random caption, pads it to 22 tokens, crops the motion to a multiple of 4 frames (one unit
//! shorter with probability 1/3) at a random offset, normalizes it and zero-pads it to 196.

use super::words::{split_token, WordVectorizer, POS_CLASSES};
use crate::{Error, Result, Rng, Tensor};
use std::path::{Path, PathBuf};

/// The dataset rules that differ between HumanML3D and KIT-ML.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SplitRules {
    /// Feature channels (263 / 251).
    pub channels: usize,
    /// Shortest motion kept, in frames (40 / 24).
    pub min_len: usize,
    /// Motions of this many frames or more are dropped (200).
    pub max_len: usize,
    /// Frames per second of the time tags (20 / 12.5).
    pub fps: f64,
    /// Motions are zero-padded to this many frames (196).
    pub max_motion_length: usize,
    /// Crops are a multiple of this many frames (4).
    pub unit_length: usize,
    /// Caption words kept (20; sos and eos make 22 tokens).
    pub max_text_len: usize,
}

impl SplitRules {
    /// The rules for motions of `channels` features: HumanML3D (263) or KIT-ML (251).
    pub fn for_channels(channels: usize) -> Result<Self> {
        let (min_len, fps) = match channels {
            263 => (40, 20.0),
            251 => (24, 12.5),
            c => return Err(Error::invalid(format!("motions of {c} channels are neither HumanML3D (263) nor KIT-ML (251)"))),
        };
        Ok(SplitRules { channels, min_len, max_len: 200, fps, max_motion_length: 196, unit_length: 4, max_text_len: 20 })
    }

    /// Whether a motion of `len` frames is kept.
    pub fn keeps(&self, len: usize) -> bool {
        len >= self.min_len && len < self.max_len
    }

    /// Tokens per padded caption (sos + words + eos, 22).
    pub fn tokens(&self) -> usize {
        self.max_text_len + 2
    }
}

/// One caption: the raw text (what CLIP reads) and its `word/POS` tokens.
#[derive(Clone, Debug, PartialEq)]
pub struct Caption {
    /// The caption.
    pub text: String,
    /// `word/POS` tokens.
    pub tokens: Vec<String>,
}

/// A test item: a motion (a whole clip, or the sub-clip of a time-tagged caption) and its
/// captions.
#[derive(Clone, Debug)]
pub struct Item {
    /// The motion id (sub-clips: `ID#from#to`).
    pub name: String,
    /// Raw features `[frames, channels]`.
    pub motion: Tensor,
    /// Its captions (one per sub-clip).
    pub captions: Vec<Caption>,
}

/// The test split as the official loader keeps it.
#[derive(Clone, Debug)]
pub struct TestSplit {
    /// The dataset directory.
    pub dir: PathBuf,
    /// Its rules.
    pub rules: SplitRules,
    /// The items, in the order of `test.txt` (an id's sub-clips before the id itself).
    pub items: Vec<Item>,
    /// Ids of `test.txt` read.
    pub ids: usize,
    /// What the official loader drops, with why: (id, reason).
    pub skipped: Vec<(String, String)>,
}

/// Python's `int(x)` of a float (truncation toward zero); None for NaN or infinity.
fn py_int(x: f64) -> Option<i64> {
    x.is_finite().then_some(x.trunc() as i64)
}

/// Python's `seq[a:b]` bounds for a sequence of `len` (negative indices count from the end).
fn py_slice(len: usize, a: i64, b: i64) -> (usize, usize) {
    let fix = |i: i64| -> usize {
        let i = if i < 0 { i + len as i64 } else { i };
        i.clamp(0, len as i64) as usize
    };
    let (a, b) = (fix(a), fix(b));
    (a, b.max(a))
}

/// Python's `float(s)` for the time tags (`nan` becomes 0 afterwards, as the loader does).
fn py_float(s: &str) -> Option<f64> {
    let v: f64 = s.trim().parse().ok()?;
    Some(if v.is_nan() { 0.0 } else { v })
}

impl TestSplit {
    /// Reads `dir/test.txt`, `dir/new_joint_vecs/`, `dir/texts/` under `rules`. Ids the official
    /// loader would drop (too short or long, a file missing, a line it cannot parse) are listed in
    /// [`TestSplit::skipped`]; a motion of the wrong channel count or a token that is not
    /// `word/POS` (on which the official loader fails) is an error naming the file.
    pub fn read(dir: &Path, rules: SplitRules) -> Result<TestSplit> {
        let list = dir.join("test.txt");
        let ids: Vec<String> = crate::io::read_text(&list)?.lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect();
        if ids.is_empty() {
            return Err(Error::format(&list, "no ids: the test split is empty"));
        }
        let motions = dir.join("new_joint_vecs");
        let texts = dir.join("texts");
        for d in [&motions, &texts] {
            if !d.is_dir() {
                return Err(Error::format(d, "is not a directory: expected the HumanML3D / KIT-ML layout (test.txt, new_joint_vecs/, texts/)"));
            }
        }
        let mut split = TestSplit { dir: dir.to_path_buf(), rules, items: Vec::new(), ids: ids.len(), skipped: Vec::new() };
        for id in &ids {
            let mpath = motions.join(format!("{id}.npy"));
            if !mpath.is_file() {
                split.skipped.push((id.clone(), format!("no {}", mpath.display())));
                continue;
            }
            let motion = crate::io::npy::read_npy_f32(&mpath)?;
            if motion.shape.len() != 2 || motion.shape[1] != rules.channels {
                return Err(Error::format(&mpath, format!("expected features of shape (frames, {}), got {:?}", rules.channels, motion.shape)));
            }
            if let Some((i, _)) = motion.data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(Error::format(&mpath, format!("non-finite feature at frame {}, channel {}", i / rules.channels, i % rules.channels)));
            }
            let frames = motion.shape[0];
            if !rules.keeps(frames) {
                split.skipped.push((id.clone(), format!("{frames} frames, outside {}..{}", rules.min_len, rules.max_len)));
                continue;
            }
            let tpath = texts.join(format!("{id}.txt"));
            if !tpath.is_file() {
                split.skipped.push((id.clone(), format!("no {}", tpath.display())));
                continue;
            }
            let mut whole = Vec::new();
            let mut broken = None;
            for (n, line) in crate::io::read_text(&tpath)?.lines().enumerate() {
                let parts: Vec<&str> = line.trim().split('#').collect();
                let tags = match (parts.len() >= 4).then(|| (py_float(parts[2]), py_float(parts[3]))) {
                    Some((Some(f), Some(t))) => (f, t),
                    // The official loader fails on such a line and drops the id's whole clip.
                    _ => {
                        broken = Some(format!("{} line {}: not `caption#tokens#from#to`", tpath.display(), n + 1));
                        break;
                    }
                };
                let tokens: Vec<String> = parts[1].split(' ').map(str::to_string).collect();
                if let Some(t) = tokens.iter().find(|t| split_token(t).is_err()) {
                    return Err(Error::format(&tpath, format!("line {}: token `{t}` is not of the form word/POS", n + 1)));
                }
                let caption = Caption { text: parts[0].to_string(), tokens };
                if tags == (0.0, 0.0) {
                    whole.push(caption);
                    continue;
                }
                let (Some(a), Some(b)) = (py_int(tags.0 * rules.fps), py_int(tags.1 * rules.fps)) else {
                    continue;
                };
                let (a, b) = py_slice(frames, a, b);
                if !rules.keeps(b - a) {
                    continue;
                }
                let c = rules.channels;
                let sub = Tensor::new(vec![b - a, c], motion.data[a * c..b * c].to_vec())?;
                split.items.push(Item { name: format!("{id}#{}#{}", parts[2], parts[3]), motion: sub, captions: vec![caption] });
            }
            if let Some(why) = broken {
                split.skipped.push((id.clone(), why));
                continue;
            }
            if whole.is_empty() {
                continue;
            }
            split.items.push(Item { name: id.clone(), motion, captions: whole });
        }
        if split.items.is_empty() {
            return Err(Error::format(dir, format!("no test motions kept from {} ids ({} skipped, first: {:?})", split.ids, split.skipped.len(), split.skipped.first())));
        }
        Ok(split)
    }
}

/// One draw of an item, as the official `__getitem__` returns it.
#[derive(Clone, Debug)]
pub struct Sample {
    /// The item's name.
    pub name: String,
    /// The chosen caption (what CLIP reads).
    pub caption: String,
    /// `[tokens, word]` GloVe vectors of sos, the words, eos and unk padding.
    pub word_embs: Vec<f32>,
    /// `[tokens, 15]` part-of-speech one-hots.
    pub pos_ohot: Vec<f32>,
    /// Tokens before the padding (sos and eos included).
    pub sent_len: usize,
    /// `[max_motion_length, channels]` normalized crop, zero past `m_length`.
    pub motion: Vec<f32>,
    /// Frames of the crop (a multiple of `unit_length`).
    pub m_length: usize,
}

/// Draws item `item`: a caption, its padded tokens, and a normalized crop of the motion. The
/// draws from `rng`, in order: the caption, the crop's coin (one unit shorter on 1 in 3), its
/// offset.
pub fn sample(item: &Item, rules: &SplitRules, words: &WordVectorizer, mean: &[f32], std: &[f32], rng: &mut Rng) -> Result<Sample> {
    let cap = &item.captions[rng.below(item.captions.len())];
    let mut tokens: Vec<&str> = cap.tokens.iter().map(String::as_str).collect();
    let sent_len;
    if tokens.len() < rules.max_text_len {
        tokens.insert(0, "sos/OTHER");
        tokens.push("eos/OTHER");
        sent_len = tokens.len();
        tokens.resize(rules.tokens(), "unk/OTHER");
    } else {
        tokens.truncate(rules.max_text_len);
        tokens.insert(0, "sos/OTHER");
        tokens.push("eos/OTHER");
        sent_len = tokens.len();
    }
    let dim = words.glove.dim();
    let mut word_embs = Vec::with_capacity(tokens.len() * dim);
    let mut pos_ohot = vec![0f32; tokens.len() * POS_CLASSES.len()];
    for (k, t) in tokens.iter().enumerate() {
        let (v, pos) = words.lookup(t)?;
        word_embs.extend_from_slice(v);
        pos_ohot[k * POS_CLASSES.len() + pos] = 1.0;
    }
    let frames = item.motion.shape[0];
    let unit = rules.unit_length;
    let double = unit < 10 && rng.below(3) == 2;
    let m_length = if double { (frames / unit - 1) * unit } else { frames / unit * unit };
    let start = rng.below(frames - m_length + 1);
    let c = rules.channels;
    let mut motion = vec![0f32; rules.max_motion_length.max(m_length) * c];
    for t in 0..m_length {
        for k in 0..c {
            motion[t * c + k] = (item.motion.data[(start + t) * c + k] - mean[k]) / std[k];
        }
    }
    motion.truncate(rules.max_motion_length * c);
    Ok(Sample { name: item.name.clone(), caption: cap.text.clone(), word_embs, pos_ohot, sent_len, motion, m_length })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn python_slices_and_ints() {
        assert_eq!(py_slice(100, 10, 172), (10, 100));
        assert_eq!(py_slice(100, -10, 200), (90, 100));
        assert_eq!(py_slice(100, 50, 20), (50, 50));
        assert_eq!(py_int(8.6 * 20.0), Some(172));
        assert_eq!(py_int(-0.5), Some(0));
        assert_eq!(py_float("nan"), Some(0.0));
        assert_eq!(py_float("x"), None);
    }
}
