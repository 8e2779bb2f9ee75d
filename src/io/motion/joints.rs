//! Features to joint positions (`recover_from_ric`, spec §4.4), feature (de)normalisation, and
//! the [`Motion`] every exporter takes.

use super::skeleton::Skeleton;
use crate::error::{Error, Result};
use crate::tensor::Tensor;
use glam::{DQuat, DVec3, Quat, Vec3};

/// A motion ready for export: joint positions plus what is needed to interpret them.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// The de-normalised feature vectors (T, 263 | 251) the joints were recovered from, if known.
    pub features: Option<Tensor>,
    /// Joint positions, shape (T, J, 3), y up, in the skeleton's units (HumanML3D: metres,
    /// KIT: millimetres).
    pub joints: Tensor,
    /// Frames per second (HumanML3D 20, KIT 12.5).
    pub fps: f32,
    /// The skeleton the joints follow; `skeleton.num_joints()` equals J.
    pub skeleton: Skeleton,
}

impl Motion {
    /// Frames `from..` of this motion (its features and joints; the same values, not
    /// recomputed): e.g. the new frames of a continuation.
    pub fn tail(&self, from: usize) -> Result<Motion> {
        let t = self.num_frames();
        if from > t {
            return Err(Error::invalid(format!("frame {from} is past the motion's {t} frames")));
        }
        let cut = |x: &Tensor| -> Result<Tensor> {
            let per = x.numel() / t.max(1);
            let mut shape = x.shape.clone();
            shape[0] = t - from;
            Tensor::new(shape, x.data[from * per..].to_vec())
        };
        Ok(Motion { features: self.features.as_ref().map(cut).transpose()?, joints: cut(&self.joints)?, fps: self.fps, skeleton: self.skeleton.clone() })
    }
    /// Wraps joint positions (T, J, 3) with `skeleton`; fps is the skeleton's.
    pub fn from_joints(joints: Tensor, skeleton: Skeleton) -> Result<Self> {
        check_joints(&joints, skeleton.num_joints())?;
        Ok(Motion {
            features: None,
            fps: skeleton.fps,
            joints,
            skeleton,
        })
    }
    /// Recovers the joints from de-normalised features (T, 263 | 251) and keeps the features.
    /// The skeleton is inferred from the channel count.
    pub fn from_features(features: Tensor) -> Result<Self> {
        let features = squeeze_batch(features)?;
        let skeleton = Skeleton::from_feature_dim(features.dim(-1))?;
        let joints = recover_from_ric(&features, skeleton.num_joints())?;
        Ok(Motion {
            features: Some(features),
            fps: skeleton.fps,
            joints,
            skeleton,
        })
    }
    /// Number of frames T.
    pub fn num_frames(&self) -> usize {
        self.joints.shape[0]
    }
    /// Number of joints J.
    pub fn num_joints(&self) -> usize {
        self.joints.shape[1]
    }
    /// Position of joint `j` at frame `t`.
    pub fn joint(&self, t: usize, j: usize) -> [f32; 3] {
        let o = (t * self.num_joints() + j) * 3;
        [
            self.joints.data[o],
            self.joints.data[o + 1],
            self.joints.data[o + 2],
        ]
    }
    /// The motion as rotations on its dataset's fixed rig ([`super::rig`]: root position, root
    /// yaw and local unit quaternions per frame).
    pub fn rig_motion(&self) -> Result<super::rig::RigMotion> {
        super::rig::solve(self, super::rig::Rig::for_dataset(self.skeleton.dataset))
    }
    /// Checks that the joints tensor and the skeleton agree and that every value is finite.
    pub fn validate(&self) -> Result<()> {
        check_joints(&self.joints, self.skeleton.num_joints())?;
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(Error::invalid(format!(
                "motion fps must be positive, got {}",
                self.fps
            )));
        }
        if let Some(i) = self.joints.data.iter().position(|v| !v.is_finite()) {
            let (t, j) = (i / 3 / self.num_joints(), i / 3 % self.num_joints());
            return Err(Error::invalid(format!(
                "joint positions: non-finite value at frame {t}, joint {j}"
            )));
        }
        Ok(())
    }
}

fn check_joints(joints: &Tensor, j: usize) -> Result<()> {
    if joints.shape.len() != 3 || joints.shape[1] != j || joints.shape[2] != 3 {
        return Err(Error::Shape {
            name: "joints".into(),
            expected: format!("(T, {j}, 3)"),
            got: format!("{:?}", joints.shape),
        });
    }
    Ok(())
}

/// Accepts (T, D) or (1, T, D) and returns (T, D).
fn squeeze_batch(f: Tensor) -> Result<Tensor> {
    match f.shape.len() {
        2 => Ok(f),
        3 if f.shape[0] == 1 => {
            let s = [f.shape[1], f.shape[2]];
            f.reshape(&s)
        }
        _ => Err(Error::Shape {
            name: "features".into(),
            expected: "(T, D) or (1, T, D)".into(),
            got: format!("{:?}", f.shape),
        }),
    }
}

/// Checks `features` for `recover_from_ric` with `joints` joints; returns (T, D).
fn check_features(features: &Tensor, joints: usize) -> Result<(usize, usize)> {
    if joints < 1 {
        return Err(Error::invalid(
            "recover_from_ric: joints must be at least 1",
        ));
    }
    let d_expected = 12 * joints - 1;
    let (t, d) = match features.shape.as_slice() {
        [t, d] => (*t, *d),
        [1, t, d] => (*t, *d),
        s => {
            return Err(Error::Shape {
                name: "features".into(),
                expected: format!("(T, {d_expected}) or (1, T, {d_expected})"),
                got: format!("{s:?}"),
            })
        }
    };
    if d != d_expected {
        return Err(Error::Shape {
            name: "features".into(),
            expected: format!("(T, {d_expected}) for {joints} joints"),
            got: format!("{:?}", features.shape),
        });
    }
    Ok((t, d))
}

/// Features to joint positions, exactly as `recover_from_ric(feat, J)` of the official code
/// (spec §4.4): the root yaw θ_t is the exclusive cumulative sum of channel 0 and the root
/// quaternion is (cos θ, 0, sin θ, 0); root XZ velocities of frame t−1 are rotated by frame t's
/// inverse quaternion and summed inclusively; root y is channel 3; the ric positions of joints
/// 1..J−1 are rotated by the inverse quaternion and offset by the root's XZ.
///
/// `features`: de-normalised, (T, 12·J − 1) or (1, T, 12·J − 1). Returns (T, J, 3).
/// Rotations run in f32 (glam); the cumulative sums are accumulated in f64, which reproduces
/// HumanML3D's joints more closely than the official f32 cumsum.
pub fn recover_from_ric(features: &Tensor, joints: usize) -> Result<Tensor> {
    let (t_len, d) = check_features(features, joints)?;
    let f = &features.data;
    let mut out = vec![0f32; t_len * joints * 3];
    let mut theta = 0f64; // exclusive cumsum of channel 0
    let mut root = DVec3::ZERO; // inclusive cumsum of rotated velocities
    for t in 0..t_len {
        let row = &f[t * d..(t + 1) * d];
        if t > 0 {
            theta += f[(t - 1) * d] as f64;
        }
        // q_t = (w=cos θ, x=0, y=sin θ, z=0); inverse = conjugate.
        let qd = DQuat::from_xyzw(0.0, theta.sin(), 0.0, theta.cos());
        let qinv_d = qd.conjugate();
        if t > 0 {
            let prev = &f[(t - 1) * d..t * d];
            let v = DVec3::new(prev[1] as f64, 0.0, prev[2] as f64);
            root += qinv_d * v;
        }
        let o = t * joints * 3;
        out[o] = root.x as f32;
        out[o + 1] = row[3];
        out[o + 2] = root.z as f32;
        let qinv = Quat::from_xyzw(0.0, theta.sin() as f32, 0.0, theta.cos() as f32).conjugate();
        for j in 1..joints {
            let k = 4 + 3 * (j - 1);
            let p = qinv * Vec3::new(row[k], row[k + 1], row[k + 2]);
            let oj = o + 3 * j;
            out[oj] = (p.x as f64 + root.x) as f32;
            out[oj + 1] = p.y;
            out[oj + 2] = (p.z as f64 + root.z) as f32;
        }
    }
    Tensor::new(vec![t_len, joints, 3], out)
}

/// Scalar closed-form reference of [`recover_from_ric`], all in f64 and without glam: rotating
/// by the inverse root quaternion is `x' = cos2θ·x − sin2θ·z`, `z' = sin2θ·x + cos2θ·z`.
/// Returns (T, J, 3) as f64, row-major.
pub fn recover_from_ric_reference(features: &Tensor, joints: usize) -> Result<Vec<f64>> {
    let (t_len, d) = check_features(features, joints)?;
    let f = |t: usize, c: usize| features.data[t * d + c] as f64;
    let mut out = vec![0f64; t_len * joints * 3];
    let mut theta = 0f64;
    let (mut rx, mut rz) = (0f64, 0f64);
    for t in 0..t_len {
        if t > 0 {
            theta += f(t - 1, 0);
        }
        let (s2, c2) = (2.0 * theta).sin_cos();
        if t > 0 {
            let (vx, vz) = (f(t - 1, 1), f(t - 1, 2));
            rx += c2 * vx - s2 * vz;
            rz += s2 * vx + c2 * vz;
        }
        let o = t * joints * 3;
        out[o] = rx;
        out[o + 1] = f(t, 3);
        out[o + 2] = rz;
        for j in 1..joints {
            let k = 4 + 3 * (j - 1);
            let (x, y, z) = (f(t, k), f(t, k + 1), f(t, k + 2));
            out[o + 3 * j] = c2 * x - s2 * z + rx;
            out[o + 3 * j + 1] = y;
            out[o + 3 * j + 2] = s2 * x + c2 * z + rz;
        }
    }
    Ok(out)
}

fn check_stats(features: &Tensor, mean: &Tensor, std: &Tensor) -> Result<usize> {
    let d = *features
        .shape
        .last()
        .ok_or_else(|| Error::invalid("features: empty shape"))?;
    for (name, s) in [("mean", mean), ("std", std)] {
        if s.numel() != d {
            return Err(Error::Shape {
                name: name.into(),
                expected: format!("({d},) to match the features' last dimension"),
                got: format!("{:?}", s.shape),
            });
        }
        if let Some(m) = crate::io::finite::stats_problem(&s.data, &s.shape, name == "std") {
            return Err(Error::invalid(format!("{name} is {m}")));
        }
    }
    Ok(d)
}

/// De-normalises model output: `x·std + mean` per channel (last dimension).
pub fn denormalize(features: &Tensor, mean: &Tensor, std: &Tensor) -> Result<Tensor> {
    let d = check_stats(features, mean, std)?;
    let data = features
        .data
        .iter()
        .enumerate()
        .map(|(i, &x)| x * std.data[i % d] + mean.data[i % d])
        .collect();
    Tensor::new(features.shape.clone(), data)
}

/// Normalises features: `(x − mean) / std` per channel (last dimension).
pub fn normalize(features: &Tensor, mean: &Tensor, std: &Tensor) -> Result<Tensor> {
    let d = check_stats(features, mean, std)?;
    let data = features
        .data
        .iter()
        .enumerate()
        .map(|(i, &x)| (x - mean.data[i % d]) / std.data[i % d])
        .collect();
    Tensor::new(features.shape.clone(), data)
}
