//! JSON export of joint positions:
//! `{ "fps", "unit", "joint_names", "parents", "frames": [[[x,y,z], ...J], ...T], "text"? }`.

use super::joints::Motion;
use crate::error::{Error, Result};
use crate::io::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The JSON document, also usable to read an export back.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionJson {
    /// Frames per second.
    pub fps: f32,
    /// Unit of the positions (`"m"` for HumanML3D, `"mm"` for KIT).
    #[serde(default)]
    pub unit: String,
    /// Joint names, J of them.
    pub joint_names: Vec<String>,
    /// Parent index of each joint, −1 for the root.
    pub parents: Vec<i32>,
    /// T frames of J positions `[x, y, z]` (y up).
    pub frames: Vec<Vec<[f32; 3]>>,
    /// The caption the motion was generated from, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text: Option<String>,
}

impl MotionJson {
    /// Builds the document for `motion`; an empty caption is left out.
    pub fn from_motion(motion: &Motion, caption: &str) -> Result<Self> {
        motion.validate()?;
        let (t_len, j_len) = (motion.num_frames(), motion.num_joints());
        let frames = (0..t_len)
            .map(|t| (0..j_len).map(|j| motion.joint(t, j)).collect())
            .collect();
        Ok(MotionJson {
            fps: motion.fps,
            unit: motion.skeleton.unit.to_string(),
            joint_names: motion
                .skeleton
                .joint_names
                .iter()
                .map(|s| s.to_string())
                .collect(),
            parents: motion.skeleton.parents.to_vec(),
            frames,
            text: if caption.is_empty() {
                None
            } else {
                Some(caption.to_string())
            },
        })
    }
}

/// Serialises `motion` (and `caption`, if not empty) to JSON text.
pub fn encode_json(motion: &Motion, caption: &str) -> Result<String> {
    let doc = MotionJson::from_motion(motion, caption)?;
    serde_json::to_string(&doc).map_err(|e| Error::invalid(format!("encoding motion JSON: {e}")))
}

/// Writes the JSON export to `path` atomically.
pub fn write_json(motion: &Motion, path: &Path, caption: &str) -> Result<()> {
    let s = encode_json(motion, caption)?;
    write_atomic(path, s.as_bytes())
}

/// Reads a JSON export back.
pub fn read_json(path: &Path) -> Result<MotionJson> {
    let s = crate::io::read_text(path)?;
    serde_json::from_str(&s)
        .map_err(|e| Error::format(path, format!("not a motion JSON export: {e}")))
}
