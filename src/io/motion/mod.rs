//! Motion output: features → joint positions ([`joints`]), the dataset skeletons ([`skeleton`]),
//! the fixed rig of each dataset and motions as rotations on it ([`rig`]), and the exporters:
//! BVH ([`bvh`]), JSON ([`json`]), animated stick-figure GIF ([`gif`]) and `.npy` joints.
//! [`export`] picks the exporter from the file extension.

pub mod bvh;
#[cfg(feature = "gif")]
pub mod gif;
pub mod joints;
pub mod json;
pub mod rig;
mod rotation;
pub mod skeleton;

pub use joints::{denormalize, normalize, recover_from_ric, recover_from_ric_reference, Motion};
pub use rig::{Pose, Rig, RigMotion};
pub use skeleton::{Dataset, Skeleton};

use crate::error::{Error, Result};
use std::path::Path;

/// File extensions [`export`] understands.
pub const SUPPORTED_EXTENSIONS: [&str; 4] = ["bvh", "npy", "json", "gif"];

/// Writes `motion` to `path`, choosing the format from the extension (case-insensitive):
/// `.bvh` (rig and animation), `.npy` (joints, T×J×3 f32), `.json` (joints plus metadata and the
/// caption), `.gif` (stick figure with the caption). The file is written atomically, so a failure
/// never leaves a half-written output; an unknown extension is an error listing the supported ones.
pub fn export(motion: &Motion, path: &Path, caption: &str) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    if !SUPPORTED_EXTENSIONS.contains(&ext.as_str()) {
        return Err(check_format(path, "the output").err().unwrap_or_else(|| Error::invalid(format!("{}: no writer for this format", path.display()))));
    }
    let bytes = encode(motion, &ext, caption).map_err(|e| match e {
        Error::Invalid(msg) if msg.starts_with("the motion has no frames") => Error::invalid(format!("{}: {msg}", path.display())),
        e => e,
    })?;
    crate::io::write_atomic(path, &bytes)
}

/// The bytes [`export`] writes for a file of extension `ext` (`bvh`, `npy`, `json`, `gif`;
/// lower case), in memory (a server's answer is the file's bytes exactly).
pub fn encode(motion: &Motion, ext: &str, caption: &str) -> Result<Vec<u8>> {
    if motion.joints.shape.first() == Some(&0) {
        return Err(Error::invalid("the motion has no frames; nothing to write (its features had 0 rows)"));
    }
    match ext {
        "bvh" => Ok(bvh::encode_bvh(motion, &bvh::BvhOptions::default())?.into_bytes()),
        "npy" => {
            motion.validate()?;
            crate::io::npy::encode_npy_f32(&motion.joints)
        }
        "json" => Ok(json::encode_json(motion, caption)?.into_bytes()),
        #[cfg(feature = "gif")]
        "gif" => gif::render_gif(motion, caption, &gif::GifOptions::default()),
        #[cfg(not(feature = "gif"))]
        "gif" => Err(Error::invalid("GIF export is not built in (the `gif` feature)")),
        _ => Err(Error::invalid(format!("no writer for `.{ext}` (supported: {})", SUPPORTED_EXTENSIONS.map(|e| format!(".{e}")).join(", ")))),
    }
}

/// Checks that `path`'s extension names a motion format [`export`] writes; the error names the
/// file and `flag` (e.g. `--out`) and lists the formats.
pub fn check_format(path: &Path, flag: &str) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    if SUPPORTED_EXTENSIONS.contains(&ext.as_str()) {
        return Ok(());
    }
    let what = if ext.is_empty() { "no extension".to_string() } else { format!("unknown output format `.{ext}`") };
    Err(Error::invalid(format!("{}: {flag} has {what} (supported: {})", path.display(), SUPPORTED_EXTENSIONS.map(|e| format!(".{e}")).join(", "))))
}
