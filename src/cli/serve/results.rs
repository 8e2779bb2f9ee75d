//! Finished motions kept for their downloads (`GET /v1/results/ID/FILE`): the newest
//! `--keep-results` in memory, under ids nobody can guess; nothing is written to disk.

use super::api::Format;
use crate::engine::{Composed, Generated, Segment};
use std::collections::{HashMap, VecDeque};
use std::hash::{BuildHasher, Hasher};
use std::sync::{Arc, Mutex};

/// What a request made.
pub enum Made {
    /// `POST /v1/generate`.
    Motion(Box<Generated>),
    /// `POST /v1/compose`: the motion, the script as asked and the codes kept at each switch.
    Long { composed: Box<Composed>, script: Vec<Segment>, keep: usize },
}

/// One finished motion.
pub struct Stored {
    pub id: String,
    pub made: Made,
    /// Its cross-attention picture, once drawn (by the request, or the first download of it).
    pub attention: Mutex<Option<Arc<Vec<u8>>>>,
}

impl Stored {
    pub fn motion(&self) -> &crate::io::motion::Motion {
        match &self.made {
            Made::Motion(g) => &g.motion,
            Made::Long { composed, .. } => &composed.motion,
        }
    }
    /// The caption `attt2m generate` writes into JSON and GIF files: the prompt, or the
    /// segments' texts joined by ` | `.
    pub fn caption(&self) -> String {
        match &self.made {
            Made::Motion(g) => g.text.clone(),
            Made::Long { composed, .. } => composed.segments.iter().map(|s| s.text.as_str()).collect::<Vec<_>>().join(" | "),
        }
    }
    pub fn codes(&self) -> usize {
        match &self.made {
            Made::Motion(g) => g.codes.len(),
            Made::Long { composed, .. } => composed.codes.len(),
        }
    }
    /// The motion's bytes as `attt2m generate --out motion.EXT` writes them.
    pub fn encode(&self, format: Format) -> crate::Result<Vec<u8>> {
        crate::io::motion::encode(self.motion(), format.ext(), &self.caption())
    }
    /// `generate --segments-out` of a composed motion; a generated one is one segment.
    pub fn segments(&self) -> serde_json::Value {
        match &self.made {
            Made::Long { composed, script, keep } => crate::cli::compose::segments_json(composed, composed.motion.fps, *keep, script),
            Made::Motion(g) => {
                let frames = g.motion.num_frames();
                let secs = frames as f64 / g.motion.fps as f64;
                serde_json::json!({
                    "sample": 0, "fps": g.motion.fps, "codes": g.codes.len(), "frames": frames,
                    "segments": [{ "text": g.text, "codes": [0, g.codes.len()], "frames": [0, frames], "seconds": [0.0, secs] }],
                })
            }
        }
    }
}

#[derive(Default)]
struct Kept {
    /// Ids, oldest first.
    order: VecDeque<String>,
    by_id: HashMap<String, Arc<Stored>>,
}

/// The kept results.
pub struct Results {
    cap: usize,
    kept: Mutex<Kept>,
    ids: std::collections::hash_map::RandomState,
    next: std::sync::atomic::AtomicU64,
}

impl Results {
    pub fn new(cap: usize) -> Self {
        Results { cap, kept: Mutex::default(), ids: Default::default(), next: Default::default() }
    }
    /// Keeps `made` under a new id (dropping the oldest past the cap).
    pub fn keep(&self, made: Made, attention: Option<Vec<u8>>) -> Arc<Stored> {
        let n = self.next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        // A keyed hash of a counter: unique in this process, not guessable from another id.
        let mut h = self.ids.build_hasher();
        h.write_u64(n);
        let id = format!("{:016x}{:04x}", h.finish(), n & 0xffff);
        let stored = Arc::new(Stored { id: id.clone(), made, attention: Mutex::new(attention.map(Arc::new)) });
        if self.cap == 0 {
            return stored;
        }
        let mut k = self.kept.lock().unwrap_or_else(|p| p.into_inner());
        k.order.push_back(id.clone());
        k.by_id.insert(id, stored.clone());
        while k.order.len() > self.cap {
            if let Some(old) = k.order.pop_front() {
                k.by_id.remove(&old);
            }
        }
        stored
    }
    pub fn get(&self, id: &str) -> Option<Arc<Stored>> {
        self.kept.lock().unwrap_or_else(|p| p.into_inner()).by_id.get(id).cloned()
    }
}
