//! BVH export of joint positions, and a BVH parser with forward kinematics (used by the tests
//! and handy for checking files from elsewhere).
//!
//! # The rig
//! Joints keep the dataset's names and parents. The root has 6 channels
//! (`Xposition Yposition Zposition Zrotation Yrotation Xrotation`), every other joint 3
//! (`Zrotation Yrotation Xrotation`), i.e. the local rotation is `Rz·Ry·Rx`, in degrees.
//! Leaves get an `End Site` that continues their bone. Positions are in the dataset's units
//! (HumanML3D metres, KIT millimetres); `Frame Time` is `1/fps`.
//!
//! The rest pose is a T-pose built from [`Skeleton::tpose_directions`] and the motion's own bone
//! lengths (median over frames, by default). A joint with several children (pelvis, spine3)
//! needs the children's rest offsets to form the same rigid shape as in the data, so their rest
//! directions are measured from the clip: a Procrustes mean of the child vectors over all frames,
//! turned to lie as close as possible to the T-pose template.
//!
//! # Solving rotations from positions
//! Per frame, joints are visited parents first. The root takes the observed root position. A
//! joint's global rotation must carry its children's rest offsets onto the observed child
//! positions, measured from where forward kinematics has already put the joint itself (so a
//! length mismatch higher up the chain is not passed on as a direction error):
//! * one child: the shortest-arc swing applied on top of the parent's global rotation (so twist
//!   is inherited, never invented);
//! * several children: the least-squares rotation (Horn's quaternion method, a 4×4 symmetric
//!   eigenproblem) carrying all rest offsets onto the observed vectors;
//! * no child: the parent's rotation (local identity).
//!
//! Forward kinematics of the written file then reproduces every joint up to the difference
//! between the clip's per-frame bone lengths and the constant rig lengths.

use super::joints::Motion;
use super::rotation::{anchor_rotation, fit_rotation, swing};
use super::skeleton::Skeleton;
use crate::error::{Error, Result};
use crate::io::write_atomic;
use crate::tensor::Tensor;
use glam::{DMat3, DQuat, DVec3};
use std::fmt::Write as _;
use std::path::Path;

/// Where the rig's bone lengths come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoneLengths {
    /// The median over frames of the motion's own bone lengths (reproduces the positions).
    Median,
    /// The skeleton's canonical lengths (a retarget onto the dataset's standard body).
    Canonical,
}

/// Options of the BVH writer.
#[derive(Clone, Debug)]
pub struct BvhOptions {
    /// Source of the bone lengths.
    pub bone_lengths: BoneLengths,
    /// Digits after the decimal point for offsets, positions and angles.
    pub precision: usize,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            bone_lengths: BoneLengths::Median,
            precision: 6,
        }
    }
}

/// The rig of an export: rest offsets (from each joint's parent), end-site offsets of leaves.
#[derive(Clone, Debug)]
pub struct BvhRig {
    /// Rest offset of each joint from its parent (root: zero), in the parent's frame.
    pub offsets: Vec<DVec3>,
    /// End-site offset of each leaf joint (`None` for joints with children).
    pub end_sites: Vec<Option<DVec3>>,
}

// ---------------------------------------------------------------------------------------------
// Euler angles and statistics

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

// ---------------------------------------------------------------------------------------------
// Writer

fn positions(motion: &Motion) -> Vec<Vec<DVec3>> {
    (0..motion.num_frames())
        .map(|t| {
            (0..motion.num_joints())
                .map(|j| {
                    let p = motion.joint(t, j);
                    DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
                })
                .collect()
        })
        .collect()
}

/// Builds the rest rig of `motion` (see the module docs).
pub fn build_rig(motion: &Motion, lengths: BoneLengths) -> Result<BvhRig> {
    motion.validate()?;
    let sk = &motion.skeleton;
    let nj = sk.num_joints();
    let pos = positions(motion);
    let dirs: Vec<DVec3> = sk
        .tpose_directions()
        .iter()
        .map(|d| DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64).normalize_or_zero())
        .collect();
    let mut len = vec![0.0f64; nj];
    for j in 1..nj {
        let p = sk.parent(j).expect("non-root has a parent");
        len[j] = match lengths {
            BoneLengths::Median if !pos.is_empty() => {
                median(pos.iter().map(|f| (f[j] - f[p]).length()).collect())
            }
            _ => sk.bone_lengths[j] as f64,
        };
    }
    let mut offsets: Vec<DVec3> = (0..nj).map(|j| dirs[j] * len[j]).collect();
    offsets[0] = DVec3::ZERO;
    // Joints with several children: rigid rest shape measured from the clip.
    for p in 0..nj {
        let ch = sk.children(p);
        if ch.len() < 2 || pos.is_empty() {
            continue;
        }
        let template: Vec<DVec3> = ch.iter().map(|&c| dirs[c] * len[c]).collect();
        let mut rest = template.clone();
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
            let anchor = anchor_rotation(&shaped, &ch.iter().map(|&c| dirs[c]).collect::<Vec<_>>());
            rest = shaped.iter().map(|v| anchor * *v).collect();
        }
        for (k, &c) in ch.iter().enumerate() {
            offsets[c] = rest[k];
        }
    }
    let end_sites = (0..nj)
        .map(|j| {
            if sk.children(j).is_empty() && j != 0 {
                Some(offsets[j].normalize_or_zero() * (0.5 * len[j]))
            } else {
                None
            }
        })
        .collect();
    Ok(BvhRig { offsets, end_sites })
}

/// Solves the local rotation of every joint at every frame (see the module docs).
/// Returns `local[t][j]` and the forward-kinematics positions `fk[t][j]` of the rig.
pub fn solve_rotations(motion: &Motion, rig: &BvhRig) -> (Vec<Vec<DQuat>>, Vec<Vec<DVec3>>) {
    let sk = &motion.skeleton;
    let nj = sk.num_joints();
    let children: Vec<Vec<usize>> = (0..nj).map(|j| sk.children(j)).collect();
    let pos = positions(motion);
    let mut locals = Vec::with_capacity(pos.len());
    let mut fks = Vec::with_capacity(pos.len());
    for obs in &pos {
        let mut global = vec![DQuat::IDENTITY; nj];
        let mut local = vec![DQuat::IDENTITY; nj];
        let mut fk = vec![DVec3::ZERO; nj];
        fk[0] = obs[0];
        for p in 0..nj {
            let gpp = sk.parent(p).map_or(DQuat::IDENTITY, |pp| global[pp]);
            let ch = &children[p];
            let g = match ch.len() {
                0 => gpp,
                1 => {
                    let c = ch[0];
                    (swing(gpp * rig.offsets[c], obs[c] - fk[p]) * gpp).normalize()
                }
                _ => {
                    let src: Vec<DVec3> = ch.iter().map(|&c| rig.offsets[c]).collect();
                    let dst: Vec<DVec3> = ch.iter().map(|&c| obs[c] - fk[p]).collect();
                    fit_rotation(&src, &dst)
                }
            };
            global[p] = g;
            local[p] = (gpp.conjugate() * g).normalize();
            for &c in ch {
                fk[c] = fk[p] + g * rig.offsets[c];
            }
        }
        locals.push(local);
        fks.push(fk);
    }
    (locals, fks)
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

/// Renders `motion` as BVH text.
pub fn encode_bvh(motion: &Motion, opts: &BvhOptions) -> Result<String> {
    let rig = build_rig(motion, opts.bone_lengths)?;
    let (locals, _fk) = solve_rotations(motion, &rig);
    let sk = &motion.skeleton;
    let nj = sk.num_joints();
    let children: Vec<Vec<usize>> = (0..nj).map(|j| sk.children(j)).collect();
    let prec = opts.precision;
    let mut s = String::with_capacity(64 * 1024);
    let v3 = |v: DVec3| format!("{:.p$} {:.p$} {:.p$}", v.x, v.y, v.z, p = prec);
    // Hierarchy, depth first; remember the order joints' channels are written in.
    let mut order = Vec::with_capacity(nj);
    s.push_str("HIERARCHY\n");
    struct Ctx<'a> {
        sk: &'a Skeleton,
        rig: &'a BvhRig,
        children: &'a [Vec<usize>],
        v3: &'a dyn Fn(DVec3) -> String,
    }
    fn node(s: &mut String, j: usize, depth: usize, cx: &Ctx, order: &mut Vec<usize>) {
        let Ctx {
            sk,
            rig,
            children,
            v3,
        } = *cx;
        let ind = "\t".repeat(depth);
        order.push(j);
        if j == 0 {
            let _ = writeln!(s, "{ind}ROOT {}", sk.joint_names[j]);
        } else {
            let _ = writeln!(s, "{ind}JOINT {}", sk.joint_names[j]);
        }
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
        for &c in &children[j] {
            node(s, c, depth + 1, cx, order);
        }
        if let Some(e) = rig.end_sites[j] {
            let _ = writeln!(s, "{ind}\tEnd Site");
            let _ = writeln!(s, "{ind}\t{{");
            let _ = writeln!(s, "{ind}\t\tOFFSET {}", v3(e));
            let _ = writeln!(s, "{ind}\t}}");
        }
        let _ = writeln!(s, "{ind}}}");
    }
    node(
        &mut s,
        0,
        0,
        &Ctx {
            sk,
            rig: &rig,
            children: &children,
            v3: &v3,
        },
        &mut order,
    );
    let t_len = motion.num_frames();
    let _ = writeln!(s, "MOTION");
    let _ = writeln!(s, "Frames: {t_len}");
    let _ = writeln!(s, "Frame Time: {:.6}", 1.0 / motion.fps as f64);
    let mut prev: Vec<Option<[f64; 3]>> = vec![None; nj];
    for (t, local) in locals.iter().enumerate() {
        let root = motion.joint(t, 0);
        let mut line = String::with_capacity(nj * 40);
        let _ = write!(
            line,
            "{:.p$} {:.p$} {:.p$}",
            root[0],
            root[1],
            root[2],
            p = prec
        );
        for &j in &order {
            let e = quat_to_euler_zyx(local[j]).map(f64::to_degrees);
            let e = continuous_euler(e, prev[j]);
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

    fn rand_quat(rng: &mut Rng) -> DQuat {
        DQuat::from_xyzw(
            rng.range(-1.0, 1.0) as f64,
            rng.range(-1.0, 1.0) as f64,
            rng.range(-1.0, 1.0) as f64,
            rng.range(-1.0, 1.0) as f64,
        )
        .normalize()
    }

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
