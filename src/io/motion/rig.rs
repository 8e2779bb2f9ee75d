//! The fixed rig of each dataset, and motions as rotations on it: what an engine retargets from.
//!
//! # Conventions
//! * **Axes**: the dataset's world frame. +Y is up, the body faces +Z at frame 0 (the datasets
//!   turn every clip to face +Z at its first frame) and +X is the subject's left, so
//!   (X, Y, Z) = (left, up, forward) is a right-handed frame.
//! * **Units**: those of the joints, [`Rig::unit`]: HumanML3D metres, KIT millimetres.
//! * **Hierarchy**: the dataset's joint names and parents; every parent index is smaller than its
//!   child's (topological order), the root (joint 0) has parent −1.
//! * **Rest pose**: a T-pose standing at the origin facing +Z; `offsets[j]` is joint j's rest
//!   offset from its parent, in the parent's frame. Bone lengths are the dataset's canonical
//!   ones ([`Skeleton::bone_lengths`]). Rest directions are [`Skeleton::tpose_directions`] (the
//!   dataset's `raw_offsets` with the arms sideways and the head up), except for the bones of a
//!   joint with several children (HumanML3D's pelvis: hips and spine1; spine3: neck and collars):
//!   those move as one rigid group, so their rest shape must be the body's, not the stylised axis
//!   directions (a hip is 55° below the pelvis's horizontal). HumanML3D's is measured on clip
//!   012314 ([`T2M_BRANCH_DIRS`]); KIT's keeps `raw_offsets` (no KIT clip was measured).
//! * **Quaternions**: `[x, y, z, w]`, f32, unit, active right-handed rotations of column
//!   vectors (`q·v`, glam's convention). Each joint's sign is chosen so that consecutive frames
//!   have a non-negative dot product (frame 0: `w ≥ 0`), so curves can be interpolated as stored.
//! * **Local rotations and forward kinematics** (BVH's convention: a joint's rotation turns its
//!   children's offsets): `G[root] = rotations[root]`, `G[j] = G[parent(j)]·rotations[j]`;
//!   `P[root] = root_position`, `P[j] = P[parent(j)] + G[parent(j)]·offsets[j]`.
//! * **Root yaw**: the heading of the root rotation about +Y, in radians: the angle whose
//!   `R_y` turns +Z onto the horizontal part of `G[root]·(+Z)` (positive turns +Z toward +X),
//!   unwrapped over frames (it keeps counting past ±π). `G[root] = R_y(yaw)·tilt`, where `tilt`
//!   keeps +Z in the Y–Z plane.
//!
//! # Solving rotations from joint positions
//! Per frame, joints are visited parents first, and each joint's rotation is chosen to carry its
//! children's rest offsets onto the clip's bone directions:
//! * one child: the shortest arc from the rest offset to the observed bone, in the parent's
//!   frame (no twist about the bone: a joint inherits its parent's twist, positions cannot tell
//!   it);
//! * several children: the least-squares rotation (Horn's quaternion method) carrying the rigid
//!   rest group onto the observed bone directions (fully determined);
//! * no child (feet, head, wrists): identity, as nothing observed depends on it.
//!
//! So forward kinematics gives every bone the rig's length and, below a one-child joint, exactly
//! the clip's direction; below a branching joint the best rigid fit (exact where the clip's
//! shape is the rig's, as for 012314). That is the clip retargeted onto the rig, equal to the
//! clip wherever its bone lengths and branch shapes are the rig's (HumanML3D retargets all its
//! clips onto one skeleton, whose lengths these are).

use super::joints::Motion;
use super::rotation::{anchor_rotation, fit_rotation, swing};
use super::skeleton::{Dataset, Skeleton};
use crate::error::{Error, Result};
use crate::tensor::Tensor;
use glam::{DQuat, DVec3};
use std::sync::OnceLock;

/// Rest directions of the bones below HumanML3D's branching joints, measured on clip 012314:
/// the Procrustes mean of each group over the clip (the rig of [`Rig::from_clip`]), turned so
/// the left–right line lies on X and the middle bone in the X–Y plane (a level pelvis and chest).
pub const T2M_BRANCH_DIRS: [(&str, [f64; 3]); 6] = [
    ("left_hip", [0.526489, -0.814838, -0.242588]),
    ("right_hip", [-0.603323, -0.764343, -0.227555]),
    ("spine1", [0.024934, 0.999689, 0.0]),
    ("neck", [-0.030379, 0.999538, 0.0]),
    ("left_collar", [0.481053, 0.869754, -0.110076]),
    ("right_collar", [-0.541592, 0.833989, -0.105550]),
];

/// A rig: the hierarchy and rest offsets a motion's rotations apply to (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    /// The dataset whose skeleton this is.
    pub dataset: Dataset,
    /// Joint names, in the dataset's order.
    pub joint_names: &'static [&'static str],
    /// Parent of each joint, −1 for the root; always smaller than the joint's own index.
    pub parents: &'static [i32],
    /// Rest offset of each joint from its parent, in the parent's frame (root: zero).
    pub offsets: Vec<[f32; 3]>,
    /// For each leaf joint, where its bone would end (half its length further along it), as BVH
    /// `End Site`s want; `None` for joints with children.
    pub end_sites: Vec<Option<[f32; 3]>>,
    /// Unit of the offsets: `"m"` or `"mm"`.
    pub unit: &'static str,
}

impl Rig {
    /// The fixed rig of `dataset`: the same for every clip (built once).
    pub fn for_dataset(dataset: Dataset) -> &'static Rig {
        static T2M: OnceLock<Rig> = OnceLock::new();
        static KIT: OnceLock<Rig> = OnceLock::new();
        let cell = match dataset {
            Dataset::HumanML3D => &T2M,
            Dataset::Kit => &KIT,
        };
        cell.get_or_init(|| canonical(&Skeleton::for_dataset(dataset)))
    }

    /// A rig fitted to one clip, for reproducing its positions rather than retargeting: median
    /// bone lengths over the frames, and the rigid shape of each branching joint's bones
    /// measured from the clip (a Procrustes mean, stood up like [`T2M_BRANCH_DIRS`]); other
    /// rest directions as the fixed rig's. It differs from clip to clip.
    pub fn from_clip(motion: &Motion) -> Result<Rig> {
        motion.validate()?;
        if motion.num_frames() == 0 {
            return Err(Error::invalid(
                "cannot fit a rig to a motion with no frames",
            ));
        }
        let sk = &motion.skeleton;
        let nj = sk.num_joints();
        let pos = positions(motion);
        let dirs = tpose_dirs(sk);
        let mut len = vec![0.0f64; nj];
        for (j, l) in len.iter_mut().enumerate().skip(1) {
            let p = sk.parent(j).expect("non-root has a parent");
            *l = median(pos.iter().map(|f| (f[j] - f[p]).length()).collect());
        }
        let mut offsets: Vec<DVec3> = (0..nj).map(|j| dirs[j] * len[j]).collect();
        for p in 0..nj {
            let ch = sk.children(p);
            if ch.len() < 2 {
                continue;
            }
            let template: Vec<DVec3> = ch.iter().map(|&c| dirs[c] * len[c]).collect();
            let mut rest = template;
            // A few rounds of: align every frame's group to the current shape, average.
            for _iter in 0..4 {
                let mut mean = vec![DVec3::ZERO; ch.len()];
                for f in &pos {
                    let obs: Vec<DVec3> = ch.iter().map(|&c| f[c] - f[p]).collect();
                    let g = fit_rotation(&rest, &obs).conjugate();
                    for (m, o) in mean.iter_mut().zip(&obs) {
                        *m += g * *o;
                    }
                }
                let shaped: Vec<DVec3> = mean
                    .iter()
                    .zip(&ch)
                    .map(|(m, &c)| m.normalize_or_zero() * len[c])
                    .collect();
                let anchor =
                    anchor_rotation(&shaped, &ch.iter().map(|&c| dirs[c]).collect::<Vec<_>>());
                rest = shaped.iter().map(|v| anchor * *v).collect();
            }
            for (k, &c) in ch.iter().enumerate() {
                offsets[c] = rest[k];
            }
        }
        Ok(assemble(sk, &offsets, &len))
    }

    /// Number of joints.
    pub fn num_joints(&self) -> usize {
        self.joint_names.len()
    }
    /// Parent of joint `j`, `None` for the root (the dataset skeleton's hierarchy).
    pub fn parent(&self, j: usize) -> Option<usize> {
        Skeleton::for_dataset(self.dataset).parent(j)
    }
    /// Children of joint `j`, in index order.
    pub fn children(&self, j: usize) -> Vec<usize> {
        Skeleton::for_dataset(self.dataset).children(j)
    }
    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        Skeleton::for_dataset(self.dataset).joint_index(name)
    }
    /// Position of every joint in the rest pose, root at the origin.
    pub fn rest_positions(&self) -> Vec<[f32; 3]> {
        let mut p = vec![[0.0f32; 3]; self.num_joints()];
        for j in 1..self.num_joints() {
            let (q, o) = (
                p[self.parent(j).expect("non-root has a parent")],
                self.offsets[j],
            );
            p[j] = [q[0] + o[0], q[1] + o[1], q[2] + o[2]];
        }
        p
    }
    fn offsets_f64(&self) -> Vec<DVec3> {
        self.offsets.iter().map(|o| v3(*o)).collect()
    }
}

/// One frame of a [`RigMotion`].
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    /// Position of the root joint, in the rig's units.
    pub root_position: [f32; 3],
    /// Heading of the root about +Y, radians, unwrapped over frames (module docs).
    pub root_yaw: f32,
    /// Local rotation of every joint relative to its parent, unit quaternions `[x, y, z, w]`;
    /// the root's is its rotation in the world.
    pub rotations: Vec<[f32; 4]>,
}

/// A motion as rotations on a rig: one [`Pose`] per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RigMotion {
    /// The dataset of the rig the rotations apply to.
    pub dataset: Dataset,
    /// Frames per second.
    pub fps: f32,
    /// One pose per frame.
    pub frames: Vec<Pose>,
}

impl RigMotion {
    /// Number of frames T.
    pub fn num_frames(&self) -> usize {
        self.frames.len()
    }
    /// Joint positions (T, J, 3) from the rotations, root positions and `rig`'s rest offsets
    /// (module docs). Rotations are normalised before use; a zero or non-finite one is an error.
    pub fn forward_kinematics(&self, rig: &Rig) -> Result<Tensor> {
        let nj = rig.num_joints();
        let off = rig.offsets_f64();
        let mut out = Vec::with_capacity(self.frames.len() * nj * 3);
        let mut g = vec![DQuat::IDENTITY; nj];
        let mut p = vec![DVec3::ZERO; nj];
        for (t, pose) in self.frames.iter().enumerate() {
            if pose.rotations.len() != nj {
                return Err(Error::invalid(format!(
                    "rig motion frame {t}: {} rotations for a rig of {nj} joints",
                    pose.rotations.len()
                )));
            }
            for j in 0..nj {
                let r = pose.rotations[j].map(f64::from);
                let q = DQuat::from_xyzw(r[0], r[1], r[2], r[3]);
                let n = q.length();
                if !(n.is_finite() && n > 1e-6) {
                    return Err(Error::invalid(format!(
                        "rig motion frame {t}, joint {j}: rotation {:?} is not a quaternion",
                        pose.rotations[j]
                    )));
                }
                let q = q / n;
                match rig.parent(j) {
                    None => {
                        p[j] = v3(pose.root_position);
                        g[j] = q;
                    }
                    Some(pj) => {
                        p[j] = p[pj] + g[pj] * off[j];
                        g[j] = g[pj] * q;
                    }
                }
                out.extend([p[j].x as f32, p[j].y as f32, p[j].z as f32]);
            }
        }
        Tensor::new(vec![self.frames.len(), nj, 3], out)
    }
}

/// The rotations of `motion` on `rig` (see the module docs); `rig` must be of the motion's
/// dataset.
pub fn solve(motion: &Motion, rig: &Rig) -> Result<RigMotion> {
    solve_aimed(motion, rig, Aim::Directions)
}

/// What a bone is turned toward when solving.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Aim {
    /// The clip's bone direction (child minus parent): a retarget that keeps the pose.
    Directions,
    /// The clip's child position, from where forward kinematics has put the parent: keeps the
    /// positions closest to the clip's when its bone lengths are not the rig's (a length
    /// mismatch higher up is not passed on as a position error further down).
    Positions,
}

pub(crate) fn solve_aimed(motion: &Motion, rig: &Rig, aim: Aim) -> Result<RigMotion> {
    motion.validate()?;
    if motion.skeleton.dataset != rig.dataset || motion.num_joints() != rig.num_joints() {
        return Err(Error::invalid(format!(
            "a {} motion ({} joints) cannot be solved on the {} rig ({} joints)",
            motion.skeleton.dataset.name(),
            motion.num_joints(),
            rig.dataset.name(),
            rig.num_joints()
        )));
    }
    let nj = rig.num_joints();
    let children: Vec<Vec<usize>> = (0..nj).map(|j| rig.children(j)).collect();
    let off = rig.offsets_f64();
    let mut frames = Vec::with_capacity(motion.num_frames());
    let mut prev: Option<(Vec<DQuat>, f64)> = None;
    for (t, obs) in positions(motion).into_iter().enumerate() {
        let mut global = vec![DQuat::IDENTITY; nj];
        let mut local = vec![DQuat::IDENTITY; nj];
        let mut fk = vec![DVec3::ZERO; nj];
        fk[0] = obs[0];
        for p in 0..nj {
            let gpp = rig.parent(p).map_or(DQuat::IDENTITY, |pp| global[pp]);
            let from = match aim {
                Aim::Directions => obs[p],
                Aim::Positions => fk[p],
            };
            // Directions: the rig's lengths weigh a group's bones, whatever the clip's are.
            let target = |c: usize| match aim {
                Aim::Directions => (obs[c] - from).normalize_or_zero() * off[c].length(),
                Aim::Positions => obs[c] - from,
            };
            let ch = &children[p];
            let g = match ch.len() {
                0 => gpp,
                1 => (swing(gpp * off[ch[0]], target(ch[0])) * gpp).normalize(),
                _ => {
                    let src: Vec<DVec3> = ch.iter().map(|&c| off[c]).collect();
                    let dst: Vec<DVec3> = ch.iter().map(|&c| target(c)).collect();
                    fit_rotation(&src, &dst)
                }
            };
            global[p] = g;
            // A leaf's is exactly the identity, not the rounding of gpp⁻¹·gpp.
            if !ch.is_empty() {
                local[p] = (gpp.conjugate() * g).normalize();
            }
            for &c in ch {
                fk[c] = fk[p] + g * off[c];
            }
        }
        // Sign continuity per joint, then the unwrapped heading.
        let prev_yaw = match &prev {
            Some((q_prev, yaw)) => {
                for (q, qp) in local.iter_mut().zip(q_prev) {
                    if q.dot(*qp) < 0.0 {
                        *q = -*q;
                    }
                }
                Some(*yaw)
            }
            None => {
                for q in local.iter_mut() {
                    if q.w < 0.0 {
                        *q = -*q;
                    }
                }
                None
            }
        };
        let yaw = unwrap(heading(local[0]), prev_yaw);
        frames.push(Pose {
            root_position: motion.joint(t, 0),
            root_yaw: yaw as f32,
            rotations: local
                .iter()
                .map(|q| [q.x as f32, q.y as f32, q.z as f32, q.w as f32])
                .collect(),
        });
        prev = Some((local, yaw));
    }
    Ok(RigMotion {
        dataset: rig.dataset,
        fps: motion.fps,
        frames,
    })
}

/// Heading of `q` about +Y (module docs); where `q` turns +Z vertical, from its +X axis.
fn heading(q: DQuat) -> f64 {
    let f = q * DVec3::Z;
    if f.x.hypot(f.z) > 1e-9 {
        f.x.atan2(f.z)
    } else {
        let l = q * DVec3::X;
        (-l.z).atan2(l.x)
    }
}

/// `a` plus the multiple of 2π that brings it closest to `prev`.
fn unwrap(a: f64, prev: Option<f64>) -> f64 {
    let tau = std::f64::consts::TAU;
    prev.map_or(a, |p| a + tau * ((p - a) / tau).round())
}

fn v3(a: [f32; 3]) -> DVec3 {
    DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64)
}

fn positions(motion: &Motion) -> Vec<Vec<DVec3>> {
    (0..motion.num_frames())
        .map(|t| {
            (0..motion.num_joints())
                .map(|j| v3(motion.joint(t, j)))
                .collect()
        })
        .collect()
}

fn tpose_dirs(sk: &Skeleton) -> Vec<DVec3> {
    sk.tpose_directions()
        .iter()
        .map(|d| v3(*d).normalize_or_zero())
        .collect()
}

/// The fixed rig of a dataset's skeleton (module docs).
fn canonical(sk: &Skeleton) -> Rig {
    let mut dirs = tpose_dirs(sk);
    if sk.dataset == Dataset::HumanML3D {
        for (name, d) in T2M_BRANCH_DIRS {
            let j = sk.joint_index(name).expect("a HumanML3D joint name");
            dirs[j] = DVec3::from_array(d).normalize();
        }
    }
    let len: Vec<f64> = sk.bone_lengths.iter().map(|&l| l as f64).collect();
    let offsets: Vec<DVec3> = dirs.iter().zip(&len).map(|(d, l)| *d * *l).collect();
    assemble(sk, &offsets, &len)
}

/// A rig from f64 offsets (the root's forced to zero) and bone lengths; adds the end sites.
fn assemble(sk: &Skeleton, offsets: &[DVec3], len: &[f64]) -> Rig {
    let f = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32];
    let mut o: Vec<[f32; 3]> = offsets.iter().map(|v| f(*v)).collect();
    o[0] = [0.0; 3];
    let end_sites = (0..sk.num_joints())
        .map(|j| {
            (j != 0 && sk.children(j).is_empty())
                .then(|| f(offsets[j].normalize_or_zero() * (0.5 * len[j])))
        })
        .collect();
    Rig {
        dataset: sk.dataset,
        joint_names: sk.joint_names,
        parents: sk.parents,
        offsets: o,
        end_sites,
        unit: sk.unit,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_and_unwrap() {
        for deg in [-170.0f64, -90.0, 0.0, 45.0, 179.0] {
            let a = deg.to_radians();
            // A tilt about X after the yaw does not change the heading.
            let q = DQuat::from_rotation_y(a) * DQuat::from_rotation_x(0.4);
            assert!((heading(q) - a).abs() < 1e-12, "{deg}");
        }
        // Facing straight down: the heading comes from +X.
        let q = DQuat::from_rotation_y(0.3) * DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2);
        assert!((heading(q) - 0.3).abs() < 1e-9);
        assert!((unwrap(-3.1, Some(3.1)) - (std::f64::consts::TAU - 3.1)).abs() < 1e-12);
        assert_eq!(unwrap(0.5, None), 0.5);
    }
}
