//! The fixed rig per dataset and motions as rotations on it (`io::motion::rig`), on the real
//! HumanML3D clip 012314 (tests/fixtures/humanml3d), its mirror image, its second half, and
//! motions made by forward kinematics from random rotations.

use attt2m::io::motion::bvh::{self, parse_bvh, BoneLengths, BvhOptions};
use attt2m::io::motion::rig::{self, Pose, Rig, RigMotion, T2M_BRANCH_DIRS};
use attt2m::io::motion::{Dataset, Motion, Skeleton};
use attt2m::io::npy::read_npy_f32;
use attt2m::{Rng, Tensor};
use glam::{DQuat, DVec3};
use std::path::Path;

fn fixture(name: &str) -> Tensor {
    read_npy_f32(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/humanml3d")
            .join(name),
    )
    .expect("fixture")
}

fn clip() -> Motion {
    Motion::from_joints(fixture("012314_joints.npy"), Skeleton::humanml3d()).unwrap()
}

/// Frames `from..` of `m`.
fn tail(m: &Motion, from: usize) -> Motion {
    let nj = m.num_joints();
    let data = m.joints.data[from * nj * 3..].to_vec();
    let t = m.num_frames() - from;
    Motion::from_joints(
        Tensor::new(vec![t, nj, 3], data).unwrap(),
        m.skeleton.clone(),
    )
    .unwrap()
}

/// The mirror image of `m` in the Y–Z plane: x negated, left and right joints swapped.
fn mirror(m: &Motion) -> Motion {
    let sk = &m.skeleton;
    let nj = sk.num_joints();
    let swap: Vec<usize> = (0..nj)
        .map(|j| {
            let n = sk.joint_names[j];
            let other = if let Some(r) = n.strip_prefix("left_") {
                format!("right_{r}")
            } else if let Some(r) = n.strip_prefix("right_") {
                format!("left_{r}")
            } else {
                n.to_string()
            };
            sk.joint_index(&other).unwrap()
        })
        .collect();
    let mut data = Vec::with_capacity(m.joints.data.len());
    for t in 0..m.num_frames() {
        for &s in &swap {
            let p = m.joint(t, s);
            data.extend([-p[0], p[1], p[2]]);
        }
    }
    Motion::from_joints(
        Tensor::new(m.joints.shape.clone(), data).unwrap(),
        sk.clone(),
    )
    .unwrap()
}

fn rand_unit(rng: &mut Rng) -> DVec3 {
    loop {
        let v = DVec3::new(
            rng.range(-1.0, 1.0) as f64,
            rng.range(-1.0, 1.0) as f64,
            rng.range(-1.0, 1.0) as f64,
        );
        if v.length() > 0.1 && v.length() < 1.0 {
            return v.normalize();
        }
    }
}

fn q32(q: DQuat) -> [f32; 4] {
    [q.x as f32, q.y as f32, q.z as f32, q.w as f32]
}

fn q64(q: [f32; 4]) -> DQuat {
    DQuat::from_xyzw(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64)
}

/// `frames` poses of random local rotations (up to 1.2 rad per joint), a random heading and
/// tilt of the root, and a wandering root position (in the rig's units).
fn random_rig_motion(rig: &Rig, seed: u64, frames: usize) -> RigMotion {
    let mut rng = Rng::new(seed);
    let unit = if rig.unit == "mm" { 1000.0 } else { 1.0 };
    let frames = (0..frames)
        .map(|_| {
            let mut rotations: Vec<[f32; 4]> = (0..rig.num_joints())
                .map(|_| {
                    q32(DQuat::from_axis_angle(
                        rand_unit(&mut rng),
                        rng.range(0.0, 1.2) as f64,
                    ))
                })
                .collect();
            let yaw = rng.range(-3.1, 3.1) as f64;
            let tilt = DQuat::from_axis_angle(rand_unit(&mut rng), rng.range(0.0, 0.5) as f64);
            rotations[0] = q32(DQuat::from_rotation_y(yaw) * tilt);
            Pose {
                root_position: [
                    rng.range(-2.0, 2.0) * unit,
                    rng.range(0.8, 1.0) * unit,
                    rng.range(-2.0, 2.0) * unit,
                ],
                root_yaw: yaw as f32,
                rotations,
            }
        })
        .collect();
    RigMotion {
        dataset: rig.dataset,
        fps: 20.0,
        frames,
    }
}

/// The joints forward kinematics gives for `rm` on `rig`, scaled by `scale` about the origin.
fn motion_from(rig: &Rig, rm: &RigMotion, scale: f32) -> Motion {
    let mut j = rm.forward_kinematics(rig).unwrap();
    j.data.iter_mut().for_each(|v| *v *= scale);
    Motion::from_joints(j, Skeleton::for_dataset(rig.dataset)).unwrap()
}

fn at(t: &Tensor, f: usize, j: usize) -> DVec3 {
    let nj = t.shape[1];
    let o = (f * nj + j) * 3;
    DVec3::new(t.data[o] as f64, t.data[o + 1] as f64, t.data[o + 2] as f64)
}

/// Angle between two vectors, accurate for small angles.
fn angle(a: DVec3, b: DVec3) -> f64 {
    a.cross(b).length().atan2(a.dot(b))
}

fn hierarchy_block(bvh_text: &str) -> &str {
    &bvh_text[..bvh_text.find("MOTION\n").expect("a MOTION section")]
}

/// Global rotation of every joint of `pose` (the root's is its local).
fn globals(rig: &Rig, pose: &Pose) -> Vec<DQuat> {
    let mut g: Vec<DQuat> = Vec::with_capacity(rig.num_joints());
    for j in 0..rig.num_joints() {
        let q = q64(pose.rotations[j]);
        g.push(rig.parent(j).map_or(q, |p| g[p] * q));
    }
    g
}

#[test]
fn rig_is_fixed_topological_and_canonical() {
    for ds in [Dataset::HumanML3D, Dataset::Kit] {
        let rig = Rig::for_dataset(ds);
        assert!(std::ptr::eq(rig, Rig::for_dataset(ds)), "built once");
        let sk = Skeleton::for_dataset(ds);
        let nj = sk.num_joints();
        assert_eq!(rig.num_joints(), nj);
        assert_eq!(rig.joint_names, sk.joint_names);
        assert_eq!(rig.parents, sk.parents);
        assert_eq!(rig.unit, sk.unit);
        assert_eq!(rig.parents[0], -1);
        assert_eq!(rig.offsets[0], [0.0; 3]);
        for (j, tpose) in sk.tpose_directions().iter().enumerate().skip(1) {
            let p = rig.parents[j];
            assert!(
                p >= 0 && (p as usize) < j,
                "{ds:?}: parent {p} of joint {j} is not before it"
            );
            let o = DVec3::from_array(rig.offsets[j].map(f64::from));
            let l = sk.bone_lengths[j] as f64;
            assert!(
                (o.length() - l).abs() <= 1e-6 * l,
                "{ds:?} joint {j}: length {} vs {l}",
                o.length()
            );
            // Below a one-child joint the rest direction is the T-pose's.
            if rig.children(p as usize).len() == 1 {
                let d = DVec3::from_array(tpose.map(f64::from));
                assert!(angle(o, d) < 1e-6, "{ds:?} joint {j}: rest direction {o:?}");
            }
            assert_eq!(
                rig.end_sites[j].is_some(),
                rig.children(j).is_empty(),
                "{ds:?} joint {j}"
            );
        }
        // The rest pose stands on its feet, facing +Z with its left on +X.
        let rest = rig.rest_positions();
        let y = |name: &str| rest[rig.joint_index(name).unwrap()][1];
        let x = |name: &str| rest[rig.joint_index(name).unwrap()][0];
        let (head, lfoot, lhand, rhand) = match ds {
            Dataset::HumanML3D => ("head", "left_foot", "left_wrist", "right_wrist"),
            Dataset::Kit => ("BUN", "LF", "LW", "RW"),
        };
        assert!(
            y(head) > 0.0 && y(lfoot) < 0.0 && x(lhand) > 0.0 && x(rhand) < 0.0,
            "{ds:?}"
        );
    }
}

#[test]
fn t2m_branch_shape_is_what_012314_measures() {
    // The stored rest shape of the pelvis's and spine3's bones is the one `Rig::from_clip`
    // measures on 012314, whose lengths are the canonical ones.
    let fitted = Rig::from_clip(&clip()).unwrap();
    let rig = Rig::for_dataset(Dataset::HumanML3D);
    let (mut worst_angle, mut worst_len) = (0.0f64, 0.0f64);
    for j in 1..rig.num_joints() {
        let (a, b) = (
            DVec3::from_array(fitted.offsets[j].map(f64::from)),
            DVec3::from_array(rig.offsets[j].map(f64::from)),
        );
        worst_angle = worst_angle.max(angle(a, b));
        worst_len = worst_len.max((a.length() - b.length()).abs());
    }
    println!(
        "012314's own rig vs the fixed rig: rest directions within {worst_angle:.2e} rad, lengths within {:.2e} m",
        worst_len
    );
    assert!(worst_angle < 2e-5, "{worst_angle}");
    assert!(worst_len < 1e-6, "{worst_len}");
    // Every entry names a joint, and each is below a branching joint.
    for (name, _) in T2M_BRANCH_DIRS {
        let j = rig.joint_index(name).unwrap();
        assert!(rig.children(rig.parent(j).unwrap()).len() > 1, "{name}");
    }
}

#[test]
fn two_clips_give_one_rig_and_one_hierarchy() {
    let rig = Rig::for_dataset(Dataset::HumanML3D);
    let expected = bvh::encode_hierarchy(rig, 6);
    let real = clip();
    let synthetic = motion_from(rig, &random_rig_motion(rig, 5, 30), 1.07);
    let clips = [
        ("012314", real.clone()),
        ("012314 frames 85..", tail(&real, 85)),
        ("012314 mirrored", mirror(&real)),
        ("random rotations, body x1.07", synthetic),
    ];
    for (name, m) in &clips {
        let text = bvh::encode_bvh(m, &BvhOptions::default()).unwrap();
        assert_eq!(hierarchy_block(&text), expected, "{name}");
        // The parsed offsets are the rig's.
        let file = parse_bvh(&text).unwrap();
        for bj in &file.joints {
            let j = rig.joint_index(&bj.name).unwrap();
            for k in 0..3 {
                assert!(
                    (bj.offset[k] - rig.offsets[j][k] as f64).abs() < 1e-6,
                    "{name} {}",
                    bj.name
                );
            }
        }
    }
    // The comparison can tell rigs apart: a rig fitted per clip differs for these clips.
    let fitted: Vec<Rig> = clips
        .iter()
        .map(|(_, m)| Rig::from_clip(m).unwrap())
        .collect();
    let diff = |a: &Rig, b: &Rig| {
        a.offsets
            .iter()
            .zip(&b.offsets)
            .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f32::max))
            .fold(0.0, f32::max)
    };
    for k in [2, 3] {
        let text = bvh::encode_bvh(
            &clips[k].1,
            &BvhOptions {
                bone_lengths: BoneLengths::Median,
                ..Default::default()
            },
        )
        .unwrap();
        assert_ne!(
            hierarchy_block(&text),
            expected,
            "{}: its own rig",
            clips[k].0
        );
    }
    println!(
        "rigs fitted per clip differ from 012314's by: second half {:.4} mm, mirrored {:.4} mm, x1.07 {:.4} mm",
        diff(&fitted[0], &fitted[1]) * 1e3,
        diff(&fitted[0], &fitted[2]) * 1e3,
        diff(&fitted[0], &fitted[3]) * 1e3
    );
    // KIT: two different motions, one hierarchy.
    let kit = Rig::for_dataset(Dataset::Kit);
    let kit_expected = bvh::encode_hierarchy(kit, 6);
    for (seed, scale) in [(1, 1.0), (2, 0.9)] {
        let m = motion_from(kit, &random_rig_motion(kit, seed, 12), scale);
        let text = bvh::encode_bvh(&m, &BvhOptions::default()).unwrap();
        assert_eq!(hierarchy_block(&text), kit_expected, "KIT seed {seed}");
    }
}

/// Per bone (parent → child), the largest angle over frames between the bone in `fk` and in
/// `m`, split by whether the parent has one child or several; and the largest bone length error
/// of `fk` against the rig.
fn bone_errors(rig: &Rig, m: &Motion, fk: &Tensor) -> (f64, f64, f64) {
    let (mut single, mut branch, mut len) = (0.0f64, 0.0f64, 0.0f64);
    for t in 0..m.num_frames() {
        for c in 1..rig.num_joints() {
            let p = rig.parent(c).unwrap();
            let a = at(fk, t, c) - at(fk, t, p);
            let b = at(&m.joints, t, c) - at(&m.joints, t, p);
            let e = angle(a, b);
            if rig.children(p).len() == 1 {
                single = single.max(e);
            } else {
                branch = branch.max(e);
            }
            let l = DVec3::from_array(rig.offsets[c].map(f64::from)).length();
            len = len.max((a.length() - l).abs());
        }
    }
    (single, branch, len)
}

fn max_dist(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.shape, b.shape);
    (0..a.shape[0])
        .flat_map(|t| (0..a.shape[1]).map(move |j| (t, j)))
        .map(|(t, j)| (at(a, t, j) - at(b, t, j)).length())
        .fold(0.0, f64::max)
}

#[test]
fn fk_of_solved_rotations_reproduces_the_clip() {
    let rig = Rig::for_dataset(Dataset::HumanML3D);
    let m = clip();
    let rm = m.rig_motion().unwrap();
    assert_eq!(
        (rm.num_frames(), rm.fps, rm.dataset),
        (170, 20.0, Dataset::HumanML3D)
    );
    let fk = rm.forward_kinematics(rig).unwrap();
    assert_eq!(fk.shape, vec![170, 22, 3]);
    for t in 0..170 {
        assert_eq!(rm.frames[t].root_position, m.joint(t, 0));
    }
    let (single, branch, len) = bone_errors(rig, &m, &fk);
    let pos = max_dist(&fk, &m.joints);
    println!(
        "012314 on the fixed rig: bone directions within {single:.2e} rad (one-child parents), \
         {branch:.2e} rad (pelvis, spine3); lengths within {len:.2e} m; positions within {:.4} mm",
        pos * 1e3
    );
    assert!(single < 1e-4, "{single}");
    assert!(branch < 1e-4, "{branch}");
    assert!(len < 1e-6, "{len}");
    // 012314's bone lengths are the rig's, so FK gives its positions back.
    assert!(pos < 1e-4, "{pos}");

    // The mirror image has the other side's bone lengths and a mirrored pelvis: a retarget.
    let mm = mirror(&m);
    let fk = mm.rig_motion().unwrap().forward_kinematics(rig).unwrap();
    let (single, branch, len) = bone_errors(rig, &mm, &fk);
    let pos = max_dist(&fk, &mm.joints);
    println!(
        "012314 mirrored: bone directions within {single:.2e} rad (one-child parents), \
         {:.3}° (pelvis, spine3); lengths within {len:.2e} m; positions within {:.2} mm",
        branch.to_degrees(),
        pos * 1e3
    );
    assert!(single < 1e-4, "{single}");
    assert!(branch < 5f64.to_radians(), "{branch}");
    assert!(len < 1e-6, "{len}");
}

#[test]
fn random_rotations_survive_solve_and_fk() {
    for ds in [Dataset::HumanML3D, Dataset::Kit] {
        let rig = Rig::for_dataset(ds);
        let unit = if rig.unit == "mm" { 1e-3 } else { 1.0 }; // metres per unit
        let truth = random_rig_motion(rig, 17, 60);
        let m = motion_from(rig, &truth, 1.0);
        let solved = rig::solve(&m, rig).unwrap();
        let fk = solved.forward_kinematics(rig).unwrap();
        let err = max_dist(&fk, &m.joints) * unit;
        let mut root = 1.0f64;
        let mut twist = 0.0f64;
        for (tp, sp) in truth.frames.iter().zip(&solved.frames) {
            // Joints with several children are fully determined by positions: the same global
            // rotation as the truth.
            let (gt, gs) = (globals(rig, tp), globals(rig, sp));
            for j in 0..rig.num_joints() {
                if rig.children(j).len() > 1 {
                    root = root.min(gt[j].dot(gs[j]).abs());
                }
            }
            for j in 0..rig.num_joints() {
                let q = q64(sp.rotations[j]);
                match rig.children(j).as_slice() {
                    // Leaves: identity.
                    [] => assert_eq!(sp.rotations[j], [0.0, 0.0, 0.0, 1.0], "{ds:?} leaf {j}"),
                    // One child: no twist about the bone (the axis is perpendicular to it).
                    [c] => {
                        let d = DVec3::from_array(rig.offsets[*c].map(f64::from)).normalize();
                        twist = twist.max(DVec3::new(q.x, q.y, q.z).dot(d).abs());
                    }
                    _ => {}
                }
            }
        }
        println!(
            "{ds:?} random rotations: FK(solve(FK(q))) within {:.2e} m; branching joints' \
             rotations |dot| ≥ 1 − {:.1e}; twist component ≤ {twist:.1e}",
            err,
            1.0 - root
        );
        assert!(err < 1e-4, "{ds:?}: {err} m");
        assert!(root > 1.0 - 1e-6, "{ds:?}: {root}");
        assert!(twist < 1e-6, "{ds:?}: {twist}");
    }
}

#[test]
fn quaternions_are_unit_continuous_and_yaw_is_the_roots_heading() {
    let kit = Rig::for_dataset(Dataset::Kit);
    let motions = [
        ("012314", clip()),
        ("012314 mirrored", mirror(&clip())),
        (
            "KIT random",
            motion_from(kit, &random_rig_motion(kit, 3, 40), 1.0),
        ),
    ];
    for (name, m) in &motions {
        let rm = m.rig_motion().unwrap();
        let (mut norm, mut heading) = (0.0f64, 0.0f64);
        for (t, pose) in rm.frames.iter().enumerate() {
            for (j, q) in pose.rotations.iter().enumerate() {
                norm = norm.max((q64(*q).length() - 1.0).abs());
                if t == 0 {
                    assert!(q[3] >= 0.0, "{name}: frame 0 joint {j} has w < 0");
                } else {
                    let d = q64(*q).dot(q64(rm.frames[t - 1].rotations[j]));
                    assert!(d >= 0.0, "{name}: joint {j} flips sign at frame {t}");
                }
            }
            // Turning the root back by its yaw leaves its forward axis in the Y–Z plane,
            // pointing forward.
            let yaw = pose.root_yaw as f64;
            let f = DQuat::from_rotation_y(-yaw) * q64(pose.rotations[0]) * DVec3::Z;
            heading = heading.max(f.x.abs());
            assert!(f.z > 0.0, "{name} frame {t}: yaw {yaw} faces backwards");
            if t > 0 {
                let step = (yaw - rm.frames[t - 1].root_yaw as f64).abs();
                assert!(
                    step < std::f64::consts::PI,
                    "{name}: yaw jumps by {step} at frame {t}"
                );
            }
        }
        println!("{name}: | |q| − 1 | ≤ {norm:.1e}, yaw-turned root forward x ≤ {heading:.1e}");
        assert!(norm < 1e-5, "{name}: {norm}");
        assert!(heading < 1e-5, "{name}: {heading}");
    }
    // The sense of yaw, on 012314: our heading is the pelvis's, so it follows the hip line's
    // (forward = +Y × (right hip − left hip)), up to the pelvis's tilt. The dataset's own root
    // rotation (features channel 0, a half-angle velocity: the body turns by −2θ_t about +Y)
    // is a smoothed hips-and-shoulders heading, printed for the record.
    let m = clip();
    let f = fixture("012314_features.npy");
    let rm = m.rig_motion().unwrap();
    let wrap = |d: f64| {
        (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    let (mut theta, mut vs_hips, mut vs_data) = (0.0f64, 0.0f64, 0.0f64);
    for t in 0..170 {
        if t > 0 {
            theta += f.data[(t - 1) * 263] as f64;
        }
        let yaw = rm.frames[t].root_yaw as f64;
        let fwd = DVec3::Y.cross(at(&m.joints, t, 2) - at(&m.joints, t, 1));
        vs_hips = vs_hips.max(wrap(yaw - fwd.x.atan2(fwd.z)).abs());
        vs_data = vs_data.max(wrap(yaw + 2.0 * theta).abs());
    }
    let total = rm.frames[169].root_yaw - rm.frames[0].root_yaw;
    println!(
        "012314: root yaw within {:.2}° of the hip line's heading, {:.2}° of the dataset's smoothed −2θ; turns {:.1}° over the clip",
        vs_hips.to_degrees(),
        vs_data.to_degrees(),
        total.to_degrees()
    );
    assert!(vs_hips < 10f64.to_radians(), "{}", vs_hips.to_degrees());
    assert!(total.to_degrees() > 20.0, "012314 turns left by about 30°");
}

#[test]
fn bvh_file_is_the_rig_motion() {
    // The Euler angles written are the solved quaternions: the file's forward kinematics is the
    // rig motion's, and (012314's lengths being the rig's) the clip's.
    let m = clip();
    let rig = Rig::for_dataset(Dataset::HumanML3D);
    let fk = m.rig_motion().unwrap().forward_kinematics(rig).unwrap();
    let file = parse_bvh(&bvh::encode_bvh(&m, &BvhOptions::default()).unwrap()).unwrap();
    let bfk = file.forward_kinematics();
    let mut worst = 0.0f64;
    for t in 0..m.num_frames() {
        for (k, bj) in file.joints.iter().enumerate() {
            let j = rig.joint_index(&bj.name).unwrap();
            worst = worst.max((at(&bfk, t, k) - at(&fk, t, j)).length());
        }
    }
    println!("BVH FK vs rig FK: within {:.2e} m", worst);
    assert!(worst < 1e-5, "{worst}");
    // A motion of the wrong dataset is refused by name.
    let e = rig::solve(&m, Rig::for_dataset(Dataset::Kit))
        .unwrap_err()
        .to_string();
    assert!(e.contains("t2m") && e.contains("kit"), "{e}");
}
