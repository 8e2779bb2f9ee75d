//! T2M's GloVe files (`glove/our_vab_data.npy`, `our_vab_words.pkl`, `our_vab_idx.pkl`): the
//! word vectors (V × 300 f32), the vocabulary (a pickled list of str) and the row of each word (a
//! pickled dict str → int). The pickles are plain data read by the allow-listed unpickler
//! ([`crate::io::pickle`]), which executes nothing; any global in them is refused.

use crate::error::{Error, Result};
use crate::io::pickle::{describe, unpickle, Obj, Value};
use crate::Tensor;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The word vectors of T2M's `WordVectorizer`: only the words of `our_vab_words.pkl` have a
/// vector, the one at their row in `our_vab_idx.pkl`.
#[derive(Clone, Debug)]
pub struct Glove {
    /// `[V, dim]` vectors.
    pub vectors: Tensor,
    /// Word → row of `vectors`, for the words of the vocabulary list.
    pub rows: HashMap<String, usize>,
    /// The directory the files came from (for messages).
    pub dir: PathBuf,
}

impl Glove {
    /// Reads `{dir}/{prefix}_data.npy`, `{prefix}_words.pkl` and `{prefix}_idx.pkl` (the official
    /// prefix is `our_vab`).
    pub fn read(dir: &Path, prefix: &str) -> Result<Glove> {
        let data = dir.join(format!("{prefix}_data.npy"));
        let words_path = dir.join(format!("{prefix}_words.pkl"));
        let idx_path = dir.join(format!("{prefix}_idx.pkl"));
        let vectors = crate::io::npy::read_npy_f32(&data)?;
        if vectors.shape.len() != 2 || vectors.shape[0] == 0 {
            return Err(Error::format(&data, format!("expected word vectors of shape (V, dim), got {:?}", vectors.shape)));
        }
        let words = read_str_list(&words_path)?;
        let index = read_str_int_dict(&idx_path)?;
        let mut rows = HashMap::with_capacity(words.len());
        for w in words {
            let &row = index.get(&w).ok_or_else(|| Error::format(&idx_path, format!("word `{w}` of {} has no row here", words_path.display())))?;
            let row = usize::try_from(row).ok().filter(|&r| r < vectors.shape[0]).ok_or_else(|| {
                Error::format(&idx_path, format!("word `{w}` is at row {row}, outside the {} rows of {}", vectors.shape[0], data.display()))
            })?;
            rows.insert(w, row);
        }
        let g = Glove { vectors, rows, dir: dir.to_path_buf() };
        if g.vector("unk").is_none() {
            return Err(Error::format(&words_path, "the vocabulary has no `unk` word (out-of-vocabulary tokens map to it)"));
        }
        Ok(g)
    }

    /// Vector size (300).
    pub fn dim(&self) -> usize {
        self.vectors.shape[1]
    }

    /// The vector of `word`, if it is in the vocabulary.
    pub fn vector(&self, word: &str) -> Option<&[f32]> {
        let d = self.dim();
        self.rows.get(word).map(|&r| &self.vectors.data[r * d..(r + 1) * d])
    }
}

fn read_pickle(path: &Path) -> Result<crate::io::pickle::Unpickled> {
    let bytes = crate::io::read_file(path)?;
    unpickle(path, &bytes)
}

/// A pickled list of str.
pub fn read_str_list(path: &Path) -> Result<Vec<String>> {
    let u = read_pickle(path)?;
    let items = match &u.root {
        Value::Obj(i) => match &u.objs[*i] {
            Obj::List(l) => l,
            _ => return Err(Error::format(path, "expected a pickled list of words, got another container")),
        },
        other => return Err(Error::format(path, format!("expected a pickled list of words, got {}", describe(other)))),
    };
    items
        .iter()
        .enumerate()
        .map(|(i, v)| match v {
            Value::Str(s) => Ok(s.to_string()),
            other => Err(Error::format(path, format!("item {i} is {}, not a str", describe(other)))),
        })
        .collect()
}

/// A pickled dict str → int.
pub fn read_str_int_dict(path: &Path) -> Result<HashMap<String, i64>> {
    let u = read_pickle(path)?;
    let pairs = u.dict(&u.root).ok_or_else(|| Error::format(path, format!("expected a pickled dict word → row, got {}", describe(&u.root))))?;
    pairs
        .iter()
        .map(|(k, v)| match (k, v) {
            (Value::Str(k), Value::Int(i)) => Ok((k.to_string(), *i)),
            (Value::Str(k), other) => Err(Error::format(path, format!("entry `{k}` is {}, not an int", describe(other)))),
            (other, _) => Err(Error::format(path, format!("a key is {}, not a str", describe(other)))),
        })
        .collect()
}
