//! BVH export of motions on the dataset's fixed rig, and a BVH parser with forward kinematics
//! (used by the tests and handy for checking files from elsewhere).
//!
//! # The file
//! The hierarchy is a [`Rig`]'s: joints keep the dataset's names and parents, `OFFSET`s are the
//! rig's rest offsets and leaves get an `End Site` that continues their bone by half its
//! length. The root has 6 channels (`Xposition Yposition Zposition Zrotation Yrotation
//! Xrotation`), every other joint 3 (`Zrotation Yrotation Xrotation`): the local rotation is
//! `Rz·Ry·Rx` (intrinsic Z, then Y, then X), in degrees, and a frame's angles are unwrapped
//! toward the previous frame's so curves have no jumps. Axes, units and the meaning of a local
//! rotation are the rig's ([`super::rig`]: Y up, the body facing +Z at frame 0, +X its left,
//! right-handed; HumanML3D metres, KIT millimetres). `Frame Time` is `1/fps`.
//!
//! # Which rig
//! By default ([`BoneLengths::Canonical`]) the dataset's fixed rig, [`Rig::for_dataset`]: every
//! clip gets the same HIERARCHY block and the rotations of [`rig::solve`] (the clip retargeted
//! onto the rig bone direction by bone direction; for HumanML3D's own clips, whose lengths are
//! the rig's, forward kinematics gives back their positions). [`BoneLengths::Median`] fits a
//! rig to the clip instead ([`Rig::from_clip`]) and aims every bone at the clip's child
//! position from where forward kinematics has put its parent: a file that reproduces a
//! generated motion's positions up to the frame-to-frame jitter of its bone lengths, at the
//! price of a hierarchy that differs per clip.

use super::joints::Motion;
use super::rig::{self, Aim, Rig};
use crate::error::{Error, Result};
use crate::io::write_atomic;
use crate::tensor::Tensor;
use glam::{DMat3, DQuat, DVec3};
use std::fmt::Write as _;
use std::path::Path;

/// Which rig the file uses (named after where its bone lengths come from).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoneLengths {
    /// The dataset's fixed rig, the same for every clip (canonical lengths and rest shape).
    Canonical,
    /// A rig fitted to the clip: median lengths over the frames and the clip's own shape of the
    /// branching joints' bones; reproduces the clip's positions, differs per clip.
    Median,
}

/// Options of the BVH writer.
#[derive(Clone, Debug)]
pub struct BvhOptions {
    /// Which rig (default: the dataset's fixed one).
    pub bone_lengths: BoneLengths,
    /// Digits after the decimal point for offsets, positions and angles.
    pub precision: usize,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            bone_lengths: BoneLengths::Canonical,
            precision: 6,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Euler angles

/// Decomposes `q` as `Rz(z)·Ry(y)·Rx(x)`; returns `[z, y, x]` in radians.
pub fn quat_to_euler_zyx(q: DQuat) -> [f64; 3] {
    let m = DMat3::from_quat(q);
    // Column-major: m.col(c)[r] = R[r][c].
    let (r00, r10, r20) = (m.x_axis.x, m.x_axis.y, m.x_axis.z);
    let (r11, r21) = (m.y_axis.y, m.y_axis.z);
    let (r12, r22) = (m.z_axis.y, m.z_axis.z);
    let cy = (r00 * r00 + r10 * r10).sqrt();
    let y = (-r20).atan2(cy);
    if cy > 1e-9 {
        [r10.atan2(r00), y, r21.atan2(r22)]
    } else {
        [0.0, y, (-r12).atan2(r11)]
    }
}

/// `Rz(z)·Ry(y)·Rx(x)` from `[z, y, x]` in radians.
pub fn euler_zyx_to_quat(a: [f64; 3]) -> DQuat {
    DQuat::from_rotation_z(a[0]) * DQuat::from_rotation_y(a[1]) * DQuat::from_rotation_x(a[2])
}

/// Picks, among the angle triples equivalent to `e` (±360° and the mirrored ZYX solution), the
/// one closest to `prev`, so curves have no jumps.
fn continuous_euler(e: [f64; 3], prev: Option<[f64; 3]>) -> [f64; 3] {
    let Some(prev) = prev else { return e };
    let unwrap = |v: f64, p: f64| v + (360.0 * ((p - v) / 360.0).round());
    let cand1 = [
        unwrap(e[0], prev[0]),
        unwrap(e[1], prev[1]),
        unwrap(e[2], prev[2]),
    ];
    let alt = [e[0] + 180.0, 180.0 - e[1], e[2] + 180.0];
    let cand2 = [
        unwrap(alt[0], prev[0]),
        unwrap(alt[1], prev[1]),
        unwrap(alt[2], prev[2]),
    ];
    let dist = |c: &[f64; 3]| (0..3).map(|i| (c[i] - prev[i]).abs()).sum::<f64>();
    if dist(&cand2) < dist(&cand1) {
        cand2
    } else {
        cand1
    }
}

// ---------------------------------------------------------------------------------------------
// Writer

/// The HIERARCHY block of `rig`, joints depth first with children in index order, and that
/// order (the order of the joints' channels in every frame line).
fn hierarchy(rig: &Rig, prec: usize) -> (String, Vec<usize>) {
    fn node(
        s: &mut String,
        rig: &Rig,
        j: usize,
        depth: usize,
        prec: usize,
        order: &mut Vec<usize>,
    ) {
        let ind = "\t".repeat(depth);
        let v3 = |v: [f32; 3]| {
            let v = v.map(f64::from);
            format!("{:.p$} {:.p$} {:.p$}", v[0], v[1], v[2], p = prec)
        };
        order.push(j);
        let kind = if j == 0 { "ROOT" } else { "JOINT" };
        let _ = writeln!(s, "{ind}{kind} {}", rig.joint_names[j]);
        let _ = writeln!(s, "{ind}{{");
        let _ = writeln!(s, "{ind}\tOFFSET {}", v3(rig.offsets[j]));
        if j == 0 {
            let _ = writeln!(
                s,
                "{ind}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
            );
        } else {
            let _ = writeln!(s, "{ind}\tCHANNELS 3 Zrotation Yrotation Xrotation");
        }
        for c in rig.children(j) {
            node(s, rig, c, depth + 1, prec, order);
        }
        if let Some(e) = rig.end_sites[j] {
            let _ = writeln!(s, "{ind}\tEnd Site");
            let _ = writeln!(s, "{ind}\t{{");
            let _ = writeln!(s, "{ind}\t\tOFFSET {}", v3(e));
            let _ = writeln!(s, "{ind}\t}}");
        }
        let _ = writeln!(s, "{ind}}}");
    }
    let mut s = String::from("HIERARCHY\n");
    let mut order = Vec::with_capacity(rig.num_joints());
    node(&mut s, rig, 0, 0, prec, &mut order);
    (s, order)
}

/// The HIERARCHY block a BVH file of `rig` starts with (`precision` digits after the point).
pub fn encode_hierarchy(rig: &Rig, precision: usize) -> String {
    hierarchy(rig, precision).0
}

/// Renders `motion` as BVH text.
pub fn encode_bvh(motion: &Motion, opts: &BvhOptions) -> Result<String> {
    let fitted;
    let (rig, aim) = match opts.bone_lengths {
        BoneLengths::Canonical => (Rig::for_dataset(motion.skeleton.dataset), Aim::Directions),
        BoneLengths::Median => {
            fitted = Rig::from_clip(motion)?;
            (&fitted, Aim::Positions)
        }
    };
    let rm = rig::solve_aimed(motion, rig, aim)?;
    let prec = opts.precision;
    let (mut s, order) = hierarchy(rig, prec);
    s.reserve(64 * 1024);
    let _ = writeln!(s, "MOTION");
    let _ = writeln!(s, "Frames: {}", rm.num_frames());
    let _ = writeln!(s, "Frame Time: {:.6}", 1.0 / motion.fps as f64);
    let mut prev: Vec<Option<[f64; 3]>> = vec![None; rig.num_joints()];
    for pose in &rm.frames {
        let root = pose.root_position.map(f64::from);
        let mut line = String::with_capacity(order.len() * 40);
        let _ = write!(
            line,
            "{:.p$} {:.p$} {:.p$}",
            root[0],
            root[1],
            root[2],
            p = prec
        );
        for &j in &order {
            let r = pose.rotations[j].map(f64::from);
            let q = DQuat::from_xyzw(r[0], r[1], r[2], r[3]).normalize();
            let e = continuous_euler(quat_to_euler_zyx(q).map(f64::to_degrees), prev[j]);
            prev[j] = Some(e);
            let _ = write!(line, " {:.p$} {:.p$} {:.p$}", e[0], e[1], e[2], p = prec);
        }
        s.push_str(&line);
        s.push('\n');
    }
    Ok(s)
}

/// Writes `motion` as a BVH file at `path` (default options), atomically.
pub fn write_bvh(motion: &Motion, path: &Path) -> Result<()> {
    let s = encode_bvh(motion, &BvhOptions::default())?;
    write_atomic(path, s.as_bytes())
}

// ---------------------------------------------------------------------------------------------
// Parser and forward kinematics

/// One channel of a BVH joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// Translation along X.
    Xposition,
    /// Translation along Y.
    Yposition,
    /// Translation along Z.
    Zposition,
    /// Rotation about X, degrees.
    Xrotation,
    /// Rotation about Y, degrees.
    Yrotation,
    /// Rotation about Z, degrees.
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
    /// The name as written in a BVH file.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }
}

/// A joint of a parsed BVH hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    /// Joint name.
    pub name: String,
    /// Index of the parent in [`BvhFile::joints`] (`None` for the root).
    pub parent: Option<usize>,
    /// Offset from the parent.
    pub offset: [f64; 3],
    /// Channels, in file order.
    pub channels: Vec<Channel>,
    /// End-site offsets under this joint.
    pub end_sites: Vec<[f64; 3]>,
}

/// A parsed BVH file: the hierarchy (joints in file order, parents first) and the motion.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhFile {
    /// Joints in the order they appear (which is also the order of their channels in a frame).
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channel values, one row per frame, in joint then channel order.
    pub frames: Vec<Vec<f64>>,
}

struct Tokens<'a> {
    it: std::iter::Peekable<std::str::SplitWhitespace<'a>>,
}

impl<'a> Tokens<'a> {
    fn next(&mut self, what: &str) -> Result<&'a str> {
        self.it
            .next()
            .ok_or_else(|| bvh_err(format!("unexpected end of file, expected {what}")))
    }
    fn expect(&mut self, tok: &str) -> Result<()> {
        let t = self.next(tok)?;
        if t.eq_ignore_ascii_case(tok) {
            Ok(())
        } else {
            Err(bvh_err(format!("expected `{tok}`, found `{t}`")))
        }
    }
    fn number(&mut self, what: &str) -> Result<f64> {
        let t = self.next(what)?;
        t.parse::<f64>()
            .map_err(|_| bvh_err(format!("expected a number for {what}, found `{t}`")))
    }
    fn vec3(&mut self, what: &str) -> Result<[f64; 3]> {
        Ok([self.number(what)?, self.number(what)?, self.number(what)?])
    }
}

fn bvh_err(msg: String) -> Error {
    Error::invalid(format!("BVH: {msg}"))
}

fn parse_joint(tk: &mut Tokens, parent: Option<usize>, joints: &mut Vec<BvhJoint>) -> Result<()> {
    let name = tk.next("a joint name")?.to_string();
    tk.expect("{")?;
    let me = joints.len();
    joints.push(BvhJoint {
        name,
        parent,
        offset: [0.0; 3],
        channels: vec![],
        end_sites: vec![],
    });
    loop {
        let t = tk.next("`}`")?;
        match t.to_ascii_uppercase().as_str() {
            "OFFSET" => joints[me].offset = tk.vec3("OFFSET")?,
            "CHANNELS" => {
                let n = tk.number("the channel count")?;
                if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                    return Err(bvh_err(format!(
                        "joint `{}`: bad channel count {n}",
                        joints[me].name
                    )));
                }
                let mut ch = Vec::with_capacity(n as usize);
                for _ in 0..n as usize {
                    let c = tk.next("a channel name")?;
                    ch.push(
                        Channel::parse(c)
                            .ok_or_else(|| bvh_err(format!("unknown channel `{c}`")))?,
                    );
                }
                joints[me].channels = ch;
            }
            "JOINT" => parse_joint(tk, Some(me), joints)?,
            "END" => {
                tk.expect("Site")?;
                tk.expect("{")?;
                tk.expect("OFFSET")?;
                let o = tk.vec3("End Site OFFSET")?;
                tk.expect("}")?;
                joints[me].end_sites.push(o);
            }
            "}" => return Ok(()),
            _ => {
                return Err(bvh_err(format!(
                    "joint `{}`: unexpected `{t}`",
                    joints[me].name
                )))
            }
        }
    }
}

/// Parses BVH text (one root).
pub fn parse_bvh(text: &str) -> Result<BvhFile> {
    let mut tk = Tokens {
        it: text.split_whitespace().peekable(),
    };
    tk.expect("HIERARCHY")?;
    tk.expect("ROOT")?;
    let mut joints = Vec::new();
    parse_joint(&mut tk, None, &mut joints)?;
    tk.expect("MOTION")?;
    tk.expect("Frames:")?;
    let n_frames = tk.number("the frame count")?;
    if n_frames < 0.0 || n_frames.fract() != 0.0 {
        return Err(bvh_err(format!("bad frame count {n_frames}")));
    }
    tk.expect("Frame")?;
    tk.expect("Time:")?;
    let frame_time = tk.number("the frame time")?;
    let n_ch: usize = joints.iter().map(|j| j.channels.len()).sum();
    let mut frames = Vec::with_capacity(n_frames as usize);
    for f in 0..n_frames as usize {
        let mut row = Vec::with_capacity(n_ch);
        for _ in 0..n_ch {
            row.push(tk.number(&format!("a channel value of frame {f}"))?);
        }
        frames.push(row);
    }
    if let Some(t) = tk.it.peek() {
        return Err(bvh_err(format!(
            "unexpected `{t}` after {} frames",
            frames.len()
        )));
    }
    Ok(BvhFile {
        joints,
        frame_time,
        frames,
    })
}

impl BvhFile {
    /// Number of joints (end sites not counted).
    pub fn num_joints(&self) -> usize {
        self.joints.len()
    }
    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
    /// Global positions of every joint at every frame, (T, J, 3) in file joint order. Each
    /// joint's local transform is a translation by OFFSET plus its position channels, then the
    /// product of its rotation channels in the order listed.
    pub fn forward_kinematics(&self) -> Tensor {
        let nj = self.joints.len();
        let mut out = Vec::with_capacity(self.frames.len() * nj * 3);
        let mut rot = vec![DQuat::IDENTITY; nj];
        let mut pos = vec![DVec3::ZERO; nj];
        for row in &self.frames {
            let mut k = 0;
            for (j, joint) in self.joints.iter().enumerate() {
                let mut t = DVec3::from_array(joint.offset);
                let mut r = DQuat::IDENTITY;
                for &c in &joint.channels {
                    let v = row[k];
                    k += 1;
                    match c {
                        Channel::Xposition => t.x += v,
                        Channel::Yposition => t.y += v,
                        Channel::Zposition => t.z += v,
                        Channel::Xrotation => r *= DQuat::from_rotation_x(v.to_radians()),
                        Channel::Yrotation => r *= DQuat::from_rotation_y(v.to_radians()),
                        Channel::Zrotation => r *= DQuat::from_rotation_z(v.to_radians()),
                    }
                }
                match joint.parent {
                    None => {
                        pos[j] = t;
                        rot[j] = r;
                    }
                    Some(p) => {
                        pos[j] = pos[p] + rot[p] * t;
                        rot[j] = rot[p] * r;
                    }
                }
                out.extend([pos[j].x as f32, pos[j].y as f32, pos[j].z as f32]);
            }
        }
        Tensor {
            shape: vec![self.frames.len(), nj, 3],
            data: out,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensor::Rng;

    use super::super::rotation::rand_quat;

    #[test]
    fn euler_round_trip() {
        let mut rng = Rng::new(7);
        for _ in 0..1000 {
            let q = rand_quat(&mut rng);
            let e = quat_to_euler_zyx(q);
            let q2 = euler_zyx_to_quat(e);
            assert!(q.dot(q2).abs() > 1.0 - 1e-12, "{q:?} -> {e:?} -> {q2:?}");
        }
        // Gimbal lock.
        let q = euler_zyx_to_quat([0.3, std::f64::consts::FRAC_PI_2, -0.2]);
        let q2 = euler_zyx_to_quat(quat_to_euler_zyx(q));
        assert!(q.dot(q2).abs() > 1.0 - 1e-9);
    }

    #[test]
    fn continuous_euler_keeps_rotation() {
        let e = [170.0, 20.0, -175.0];
        let c = continuous_euler(e, Some([-175.0, 25.0, 178.0]));
        let q1 = euler_zyx_to_quat(e.map(f64::to_radians));
        let q2 = euler_zyx_to_quat(c.map(f64::to_radians));
        assert!(q1.dot(q2).abs() > 1.0 - 1e-12);
        assert!((c[0] - (-190.0)).abs() < 1e-9);
    }
}
