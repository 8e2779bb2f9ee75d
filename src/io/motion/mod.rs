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
    if motion.joints.shape.first() == Some(&0) {
        return Err(Error::invalid(format!("{}: the motion has no frames; nothing to write (its features had 0 rows)", path.display())));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("bvh") => bvh::write_bvh(motion, path),
        Some("npy") => {
            motion.validate()?;
            crate::io::npy::write_npy_f32(path, &motion.joints)
        }
        Some("json") => json::write_json(motion, path, caption),
        #[cfg(feature = "gif")]
        Some("gif") => gif::write_gif(motion, path, caption, &gif::GifOptions::default()),
        #[cfg(not(feature = "gif"))]
        Some("gif") => Err(Error::invalid(format!("{}: GIF export is not built in (the `gif` feature)", path.display()))),
        other => Err(Error::invalid(format!(
            "{}: unsupported output format {}; supported extensions: {}",
            path.display(),
            match other {
                Some(e) => format!("`.{e}`"),
                None => "(no extension)".to_string(),
            },
            SUPPORTED_EXTENSIONS.map(|e| format!(".{e}")).join(", ")
        ))),
    }
}
