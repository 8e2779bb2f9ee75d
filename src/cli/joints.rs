//! `attt2m joints`: motion features (.npy) to joint positions, exported as BVH / NPY / JSON / GIF.
//!
//! ```text
//! attt2m joints --features pred.npy --mean Mean.npy --std Std.npy --out walk.bvh --out walk.gif \
//!     --caption "a person walks forward"
//! ```

use crate::io::motion::{
    check_format, denormalize, export, recover_from_ric, Dataset, Motion, Skeleton,
};
use crate::io::npy::read_npy_f32;
use anyhow::{bail, Context};
use std::path::PathBuf;

/// Arguments of `attt2m joints`.
#[derive(clap::Args, Debug, Clone)]
pub struct JointsArgs {
    /// Motion features, (T, 263) for HumanML3D or (T, 251) for KIT, or (1, T, D). Raw
    /// (de-normalised) unless --mean and --std are given.
    #[arg(long, value_name = "F.npy")]
    pub features: PathBuf,
    /// Per-channel mean (D,): the features are normalised and get de-normalised (x·std + mean).
    #[arg(long, value_name = "MEAN.npy", requires = "std")]
    pub mean: Option<PathBuf>,
    /// Per-channel standard deviation (D,), given with --mean.
    #[arg(long, value_name = "STD.npy", requires = "mean")]
    pub std: Option<PathBuf>,
    /// Dataset / skeleton: `t2m` (HumanML3D, 22 joints, 20 fps) or `kit` (21 joints, 12.5 fps).
    /// Inferred from the channel count (263 / 251) when left out.
    #[arg(long, value_name = "t2m|kit", value_parser = parse_dataset)]
    pub dataset: Option<Dataset>,
    /// Output file; the extension picks the format (.bvh, .npy, .json, .gif). Repeat for
    /// several outputs.
    #[arg(long = "out", value_name = "PATH", required = true)]
    pub out: Vec<PathBuf>,
    /// Caption drawn on the GIF and stored in the JSON.
    #[arg(long, default_value = "")]
    pub caption: String,
}

fn parse_dataset(s: &str) -> Result<Dataset, String> {
    Dataset::parse(s).map_err(|e| e.to_string())
}

/// Runs `attt2m joints`: reads the features, de-normalises them if asked, recovers the joints
/// and writes every output. Output extensions are checked before anything is computed or
/// written; each file is written atomically.
pub fn run(args: &JointsArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("--features", args.features.as_path())];
    inputs.extend(super::paths::given(&[("--mean", args.mean.as_deref()), ("--std", args.std.as_deref())]));
    let outputs: Vec<_> = args.out.iter().map(|o| ("--out", o.as_path())).collect();
    super::paths::check_outputs(&inputs, &outputs)?;
    for out in &args.out {
        check_format(out, "--out")?;
    }
    let mut features = read_npy_f32(&args.features)?;
    if features.shape.len() == 3 && features.shape[0] == 1 {
        let s = [features.shape[1], features.shape[2]];
        features = features.reshape(&s)?;
    }
    if features.shape.len() != 2 {
        bail!(
            "{}: expected features of shape (T, 263|251), got {:?}",
            args.features.display(),
            features.shape
        );
    }
    super::vq::check_finite(&args.features, &features)?;
    let dim = features.shape[1];
    let dataset = match args.dataset {
        Some(d) => {
            let want = Skeleton::for_dataset(d).feature_dim;
            if dim != want {
                bail!(
                    "{}: --dataset {} needs {want} feature channels, the file has {dim}",
                    args.features.display(),
                    d.name()
                );
            }
            d
        }
        None => Dataset::from_feature_dim(dim)
            .with_context(|| format!("{}", args.features.display()))?,
    };
    if let (Some(mp), Some(sp)) = (&args.mean, &args.std) {
        let mean = read_npy_f32(mp)?;
        let std = read_npy_f32(sp)?;
        crate::io::finite::check_stats_file(mp, &mean.data, &mean.shape, false)?;
        crate::io::finite::check_stats_file(sp, &std.data, &std.shape, true)?;
        features = denormalize(&features, &mean, &std).with_context(|| {
            format!("de-normalising with {} and {}", mp.display(), sp.display())
        })?;
    }
    let skeleton = Skeleton::for_dataset(dataset);
    let joints = recover_from_ric(&features, skeleton.num_joints())?;
    let motion = Motion {
        features: Some(features),
        joints,
        fps: skeleton.fps,
        skeleton,
    };
    motion.validate().context("recovered joints")?;
    // All outputs or none.
    crate::io::staged(|| {
        for out in &args.out {
            export(&motion, out, &args.caption)?;
        }
        anyhow::Ok(())
    })?;
    for out in &args.out {
        note!("wrote {} ({} frames, {})", out.display(), motion.num_frames(), dataset.name());
    }
    Ok(())
}
