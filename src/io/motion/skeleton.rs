//! The two skeletons of the text-to-motion datasets: HumanML3D (22 SMPL joints, 20 fps, metres)
//! and KIT-ML (21 MMM joints, 12.5 fps, millimetres).
//!
//! Facts for HumanML3D come from its `paramUtil.py` (`t2m_raw_offsets`, `t2m_kinematic_chain`) and
//! the bone lengths measured on clip 012314 (see `shared/docs/humanml3d-skeleton.md`). KIT-ML
//! follows T2M-GPT's `paramUtil` conventions (`kit_raw_offsets`, `kit_kinematic_chain`). Axes: y up,
//! the body faces +Z at frame 0, and +X is the subject's left.

use crate::error::{Error, Result};

/// Which dataset a motion belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dataset {
    /// HumanML3D ("t2m"): 263-d features, 22 joints, 20 fps, metres.
    HumanML3D,
    /// KIT Motion-Language ("kit"): 251-d features, 21 joints, 12.5 fps, millimetres.
    Kit,
}

impl std::fmt::Display for Dataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Dataset::HumanML3D => "HumanML3D",
            Dataset::Kit => "KIT-ML",
        })
    }
}

impl Dataset {
    /// Parses `t2m`, `humanml3d`, `humanml` or `kit` (case-insensitive).
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "t2m" | "humanml3d" | "humanml" | "hml3d" => Ok(Dataset::HumanML3D),
            "kit" | "kit-ml" | "kitml" => Ok(Dataset::Kit),
            other => Err(Error::invalid(format!(
                "unknown dataset `{other}`: expected `t2m` or `kit`"
            ))),
        }
    }
    /// The dataset whose feature vectors have `dim` channels (263 → HumanML3D, 251 → KIT).
    pub fn from_feature_dim(dim: usize) -> Result<Self> {
        match dim {
            263 => Ok(Dataset::HumanML3D),
            251 => Ok(Dataset::Kit),
            d => Err(Error::invalid(format!(
                "cannot infer the dataset from {d} feature channels: expected 263 (HumanML3D) or 251 (KIT)"
            ))),
        }
    }
    /// The dataset whose skeleton has `joints` joints (22 → HumanML3D, 21 → KIT).
    pub fn from_joint_count(joints: usize) -> Result<Self> {
        match joints {
            22 => Ok(Dataset::HumanML3D),
            21 => Ok(Dataset::Kit),
            j => Err(Error::invalid(format!(
                "no skeleton with {j} joints: expected 22 (HumanML3D) or 21 (KIT)"
            ))),
        }
    }
    /// Short name used on the command line: `t2m` or `kit`.
    pub fn name(self) -> &'static str {
        match self {
            Dataset::HumanML3D => "t2m",
            Dataset::Kit => "kit",
        }
    }
}

/// A skeleton: joint names, the parent of each joint, the dataset's unit rest directions and
/// canonical bone lengths, the kinematic chains used for drawing, and the frame rate.
///
/// Joints are indexed as in the dataset; every parent index is smaller than its child's, so
/// iterating joints in index order visits parents first.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    /// Which dataset this is.
    pub dataset: Dataset,
    /// Joint names, one per joint.
    pub joint_names: &'static [&'static str],
    /// Parent of each joint; `-1` for the root (joint 0).
    pub parents: &'static [i32],
    /// Unit direction of the bone from the parent to each joint, in the dataset's stylised rest
    /// pose (`raw_offsets` of `paramUtil.py`; the root's is zero).
    pub raw_offsets: &'static [[f32; 3]],
    /// Canonical length of the bone from the parent to each joint (0 for the root), in the
    /// dataset's units.
    pub bone_lengths: &'static [f32],
    /// Kinematic chains, each starting at the joint it hangs from; used to colour the drawing.
    pub chains: &'static [&'static [usize]],
    /// Frames per second of the dataset.
    pub fps: f32,
    /// Number of feature channels (12·J − 1).
    pub feature_dim: usize,
    /// Unit of the positions, for documentation and exports: `"m"` or `"mm"`.
    pub unit: &'static str,
}

const T2M_NAMES: [&str; 22] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
];

const T2M_PARENTS: [i32; 22] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
];

const T2M_RAW: [[f32; 3]; 22] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
];

/// Bone lengths of HumanML3D's target skeleton (clip 000021), metres: the median over the frames
/// of clip 012314 (HumanML3D retargets every clip onto this skeleton; 012314's lengths vary by
/// less than 1.5 µm over its frames).
const T2M_LENGTHS: [f32; 22] = [
    0.0, 0.103074, 0.1098834, 0.1315682, 0.3936232, 0.3901882, 0.1431902, 0.432433, 0.4256434,
    0.0573647, 0.1433818, 0.1494191, 0.21936, 0.1374868, 0.1433828, 0.1030392, 0.131614, 0.1229844,
    0.2568399, 0.2630919, 0.2660118, 0.2698763,
];

const T2M_CHAINS: [&[usize]; 5] = [
    &[0, 2, 5, 8, 11],
    &[0, 1, 4, 7, 10],
    &[0, 3, 6, 9, 12, 15],
    &[9, 14, 17, 19, 21],
    &[9, 13, 16, 18, 20],
];

// KIT-ML joint order of the MMM reference model as used by the KIT-ML `new_joints` files. The
// left/right labels follow the "+X is the subject's left" rule of the raw offsets [inference].
const KIT_NAMES: [&str; 21] = [
    "root", "BP", "BT", "BLN", "BUN", "LS", "LE", "LW", "RS", "RE", "RW", "LH", "LK", "LA",
    "LMrot", "LF", "RH", "RK", "RA", "RMrot", "RF",
];

const KIT_PARENTS: [i32; 21] = [
    -1, 0, 1, 2, 3, 3, 5, 6, 3, 8, 9, 0, 11, 12, 13, 14, 0, 16, 17, 18, 19,
];

const KIT_RAW: [[f32; 3]; 21] = [
    [0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, 1.0],
    [-1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, 1.0],
];

/// Approximate bone lengths of an adult MMM body in millimetres [inference: anatomical
/// proportions, not measured on KIT data]. They are the lengths of KIT's fixed rig
/// (`rig::Rig::for_dataset`), so BVH files of KIT motions are retargeted onto this body unless
/// the clip's own rig is asked for (`BoneLengths::Median`).
const KIT_LENGTHS: [f32; 21] = [
    0.0, 100.0, 180.0, 180.0, 120.0, 180.0, 290.0, 260.0, 180.0, 290.0, 260.0, 90.0, 420.0, 410.0,
    100.0, 80.0, 90.0, 420.0, 410.0, 100.0, 80.0,
];

const KIT_CHAINS: [&[usize]; 5] = [
    &[0, 11, 12, 13, 14, 15],
    &[0, 16, 17, 18, 19, 20],
    &[0, 1, 2, 3, 4],
    &[3, 5, 6, 7],
    &[3, 8, 9, 10],
];

impl Skeleton {
    /// The HumanML3D skeleton (22 SMPL joints, 20 fps, metres).
    pub fn humanml3d() -> Self {
        Skeleton {
            dataset: Dataset::HumanML3D,
            joint_names: &T2M_NAMES,
            parents: &T2M_PARENTS,
            raw_offsets: &T2M_RAW,
            bone_lengths: &T2M_LENGTHS,
            chains: &T2M_CHAINS,
            fps: 20.0,
            feature_dim: 263,
            unit: "m",
        }
    }
    /// The KIT-ML skeleton (21 joints, 12.5 fps, millimetres).
    pub fn kit() -> Self {
        Skeleton {
            dataset: Dataset::Kit,
            joint_names: &KIT_NAMES,
            parents: &KIT_PARENTS,
            raw_offsets: &KIT_RAW,
            bone_lengths: &KIT_LENGTHS,
            chains: &KIT_CHAINS,
            fps: 12.5,
            feature_dim: 251,
            unit: "mm",
        }
    }
    /// The skeleton of `dataset`.
    pub fn for_dataset(dataset: Dataset) -> Self {
        match dataset {
            Dataset::HumanML3D => Self::humanml3d(),
            Dataset::Kit => Self::kit(),
        }
    }
    /// The skeleton whose features have `dim` channels (263 or 251).
    pub fn from_feature_dim(dim: usize) -> Result<Self> {
        Dataset::from_feature_dim(dim).map(Self::for_dataset)
    }
    /// The skeleton with `joints` joints (22 or 21).
    pub fn from_joint_count(joints: usize) -> Result<Self> {
        Dataset::from_joint_count(joints).map(Self::for_dataset)
    }
    /// Number of joints.
    pub fn num_joints(&self) -> usize {
        self.joint_names.len()
    }
    /// Parent of joint `j`, `None` for the root.
    pub fn parent(&self, j: usize) -> Option<usize> {
        usize::try_from(self.parents[j]).ok()
    }
    /// Children of joint `j`, in index order.
    pub fn children(&self, j: usize) -> Vec<usize> {
        (0..self.num_joints())
            .filter(|&c| self.parent(c) == Some(j))
            .collect()
    }
    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint_names.iter().position(|n| *n == name)
    }
    /// Canonical offset of each joint from its parent: `raw_offset × bone_length` (root: zero).
    pub fn canonical_offsets(&self) -> Vec<[f32; 3]> {
        self.raw_offsets
            .iter()
            .zip(self.bone_lengths)
            .map(|(d, &l)| [d[0] * l, d[1] * l, d[2] * l])
            .collect()
    }
    /// Unit bone directions of a T-pose, the rest directions of the fixed rigs (`rig::Rig`, BVH
    /// exports): the raw offsets, except that the arms point sideways (left +X, right −X) and the
    /// head points up. This only fixes how the rest pose looks; it does not change any posed
    /// joint position.
    pub fn tpose_directions(&self) -> Vec<[f32; 3]> {
        let mut d = self.raw_offsets.to_vec();
        let set = |d: &mut Vec<[f32; 3]>, names: &[&str], v: [f32; 3]| {
            for n in names {
                if let Some(j) = self.joint_index(n) {
                    d[j] = v;
                }
            }
        };
        match self.dataset {
            Dataset::HumanML3D => {
                set(
                    &mut d,
                    &["left_shoulder", "left_elbow", "left_wrist"],
                    [1.0, 0.0, 0.0],
                );
                set(
                    &mut d,
                    &["right_shoulder", "right_elbow", "right_wrist"],
                    [-1.0, 0.0, 0.0],
                );
                set(&mut d, &["head"], [0.0, 1.0, 0.0]);
            }
            Dataset::Kit => {
                set(&mut d, &["LE", "LW"], [1.0, 0.0, 0.0]);
                set(&mut d, &["RE", "RW"], [-1.0, 0.0, 0.0]);
            }
        }
        d
    }
    /// Number of feature channels used by `recover_from_ric`: 4 + 3·(J − 1).
    pub fn ric_dim(&self) -> usize {
        4 + 3 * (self.num_joints() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_consistent() {
        for s in [Skeleton::humanml3d(), Skeleton::kit()] {
            let j = s.num_joints();
            assert_eq!(s.parents.len(), j);
            assert_eq!(s.raw_offsets.len(), j);
            assert_eq!(s.bone_lengths.len(), j);
            assert_eq!(s.feature_dim, 12 * j - 1);
            assert_eq!(s.parents[0], -1);
            for c in 1..j {
                assert!((s.parents[c] as usize) < c, "parent after child at {c}");
            }
            // Every chain is a path of parent links.
            let mut seen = vec![false; j];
            seen[0] = true;
            for chain in s.chains {
                for w in chain.windows(2) {
                    assert_eq!(s.parent(w[1]), Some(w[0]));
                    seen[w[1]] = true;
                }
            }
            assert!(seen.iter().all(|&b| b), "chains cover every joint");
        }
    }
}
