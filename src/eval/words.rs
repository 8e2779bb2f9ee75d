//! T2M's `WordVectorizer` (`utils/word_vectorizer.py`): a `word/POS` token to its GloVe vector
//! and a one-hot of 15 part-of-speech classes, where the words of five "VIP" lists get a class of
//! their own and words outside the vocabulary become `unk` with class `OTHER`.

use crate::io::glove::Glove;
use crate::{Error, Result};

/// The part-of-speech classes, in the order of their one-hot positions (`POS_enumerator`).
pub const POS_CLASSES: [&str; 15] =
    ["VERB", "NOUN", "DET", "ADP", "NUM", "AUX", "PRON", "ADJ", "ADV", "Loc_VIP", "Body_VIP", "Obj_VIP", "Act_VIP", "Desc_VIP", "OTHER"];

const LOC: &[&str] = &["left", "right", "clockwise", "counterclockwise", "anticlockwise", "forward", "back", "backward", "up", "down", "straight", "curve"];
const BODY: &[&str] = &["arm", "chin", "foot", "feet", "face", "hand", "mouth", "leg", "waist", "eye", "knee", "shoulder", "thigh"];
const OBJ: &[&str] = &["stair", "dumbbell", "chair", "window", "floor", "car", "ball", "handrail", "baseball", "basketball"];
const ACT: &[&str] = &[
    "walk", "run", "swing", "pick", "bring", "kick", "put", "squat", "throw", "hop", "dance", "jump", "turn", "stumble", "dance", "stop", "sit", "lift", "lower", "raise", "wash", "stand", "kneel",
    "stroll", "rub", "bend", "balance", "flap", "jog", "shuffle", "lean", "rotate", "spin", "spread", "climb",
];
const DESC: &[&str] = &["slowly", "carefully", "fast", "careful", "slow", "quickly", "happy", "angry", "sad", "happily", "angrily", "sadly"];

/// The VIP lists in the order the official code checks them (the first match wins).
const VIP: [(&str, &[&str]); 5] = [("Loc_VIP", LOC), ("Body_VIP", BODY), ("Obj_VIP", OBJ), ("Act_VIP", ACT), ("Desc_VIP", DESC)];

/// One-hot position of a class name; anything unknown is `OTHER`.
pub fn pos_index(pos: &str) -> usize {
    POS_CLASSES.iter().position(|&p| p == pos).unwrap_or(POS_CLASSES.len() - 1)
}

/// Splits a `word/POS` token (the POS is what follows the last `/`).
pub fn split_token(token: &str) -> Result<(&str, &str)> {
    token.rsplit_once('/').ok_or_else(|| Error::invalid(format!("token `{token}` is not of the form word/POS")))
}

/// Tokens to vectors and part-of-speech classes.
pub struct WordVectorizer {
    /// The GloVe vectors.
    pub glove: Glove,
}

impl WordVectorizer {
    /// Over `glove`.
    pub fn new(glove: Glove) -> Self {
        WordVectorizer { glove }
    }

    /// The vector and the part-of-speech class of a `word/POS` token.
    pub fn lookup(&self, token: &str) -> Result<(&[f32], usize)> {
        let (word, pos) = split_token(token)?;
        Ok(match self.glove.vector(word) {
            Some(v) => {
                let class = VIP.iter().find(|(_, list)| list.contains(&word)).map(|(c, _)| *c).unwrap_or(pos);
                (v, pos_index(class))
            }
            None => (self.glove.vector("unk").expect("Glove::read checks unk"), pos_index("OTHER")),
        })
    }
}
