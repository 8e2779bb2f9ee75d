//! Motion output layer: features → joints, BVH / JSON / GIF / NPY exports, on the real
//! HumanML3D clip 012314 (tests/fixtures/humanml3d, see tests/fixtures/NOTICE.md).

use attt2m::io::motion::bvh::{self, parse_bvh, BvhOptions, Channel};
use attt2m::io::motion::gif::{render_gif, GifOptions, Renderer};
use attt2m::io::motion::json::{encode_json, MotionJson};
use attt2m::io::motion::{
    denormalize, export, normalize, recover_from_ric, recover_from_ric_reference, Motion, Skeleton,
};
use attt2m::io::npy::{read_npy_f32, read_npy_ids, write_npy_f32};
use attt2m::{Rng, Tensor};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/humanml3d")
        .join(name)
}

fn features() -> Tensor {
    read_npy_f32(fixture("012314_features.npy")).expect("features fixture")
}

fn gt_joints() -> Tensor {
    read_npy_f32(fixture("012314_joints.npy")).expect("joints fixture")
}

fn clip() -> Motion {
    Motion::from_joints(gt_joints(), Skeleton::humanml3d()).unwrap()
}

fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// A fresh empty directory under the system temp dir.
fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("motion-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn fixtures_have_expected_shapes() {
    assert_eq!(features().shape, vec![170, 263]);
    assert_eq!(gt_joints().shape, vec![170, 22, 3]);
    assert_eq!(read_npy_f32(fixture("Mean.npy")).unwrap().shape, vec![263]);
    assert_eq!(read_npy_f32(fixture("Std.npy")).unwrap().shape, vec![263]);
}

#[test]
fn recover_from_ric_reproduces_humanml3d_joints() {
    let f = features();
    let j = recover_from_ric(&f, 22).unwrap();
    assert_eq!(j.shape, vec![170, 22, 3]);
    let err = max_abs(&j.data, &gt_joints().data);
    println!("recover_from_ric vs 012314_joints.npy: max abs {err:.3e}");
    assert!(err < 1e-5, "max abs error {err}");
    // The scalar closed form agrees too.
    let r: Vec<f32> = recover_from_ric_reference(&f, 22)
        .unwrap()
        .iter()
        .map(|&v| v as f32)
        .collect();
    let err_ref = max_abs(&r, &gt_joints().data);
    println!("reference vs 012314_joints.npy: max abs {err_ref:.3e}");
    assert!(err_ref < 1e-5);
    assert!(max_abs(&r, &j.data) < 1e-5);
    // Batched (1, T, D) input is accepted.
    let fb = f.clone().reshape(&[1, 170, 263]).unwrap();
    assert_eq!(recover_from_ric(&fb, 22).unwrap(), j);
    // Motion::from_features infers HumanML3D.
    let m = Motion::from_features(f).unwrap();
    assert_eq!(m.skeleton, Skeleton::humanml3d());
    assert_eq!(m.fps, 20.0);
    assert_eq!(m.joints, j);
}

#[test]
fn recover_from_ric_kit_matches_closed_form() {
    let mut rng = Rng::new(11);
    let t = 40;
    let mut f = rng.tensor(&[t, 251], 300.0);
    for i in 0..t {
        f.data[i * 251] = rng.range(-0.2, 0.2); // half-angle yaw velocity, radians
        f.data[i * 251 + 3] = rng.range(800.0, 1000.0); // root height, mm
    }
    let j = recover_from_ric(&f, 21).unwrap();
    assert_eq!(j.shape, vec![t, 21, 3]);
    let r = recover_from_ric_reference(&f, 21).unwrap();
    let err = j
        .data
        .iter()
        .zip(&r)
        .map(|(a, b)| (*a as f64 - b).abs())
        .fold(0.0, f64::max);
    let scale = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
    println!("KIT synthetic: max abs {err:.3e} (values up to {scale:.0})");
    assert!(err <= 1e-6 * scale, "max abs error {err}");
    let m = Motion::from_features(f).unwrap();
    assert_eq!(m.skeleton, Skeleton::kit());
    assert_eq!(m.fps, 12.5);
    // Wrong width is refused with the expected shape in the message.
    let e = recover_from_ric(&Tensor::zeros(&[5, 263]), 21)
        .unwrap_err()
        .to_string();
    assert!(e.contains("251"), "{e}");
}

#[test]
fn normalize_round_trip() {
    let f = features();
    let mean = read_npy_f32(fixture("Mean.npy")).unwrap();
    let std = read_npy_f32(fixture("Std.npy")).unwrap();
    let n = normalize(&f, &mean, &std).unwrap();
    let back = denormalize(&n, &mean, &std).unwrap();
    assert!(max_abs(&back.data, &f.data) < 1e-4);
    assert!(denormalize(&f, &Tensor::zeros(&[10]), &std).is_err());
}

#[test]
fn npy_round_trip_and_errors() {
    let dir = scratch("npy");
    let t = Rng::new(5).tensor(&[3, 4, 5], 2.0);
    let p = dir.join("t.npy");
    write_npy_f32(&p, &t).unwrap();
    assert_eq!(read_npy_f32(&p).unwrap(), t);
    // f32 file is not an id file: the error names the file and what was expected.
    let e = read_npy_ids(&p).unwrap_err().to_string();
    assert!(e.contains("t.npy") && e.contains("integer"), "{e}");
    // Not an npy at all.
    let bad = dir.join("bad.npy");
    std::fs::write(&bad, b"hello").unwrap();
    let e = read_npy_f32(&bad).unwrap_err().to_string();
    assert!(e.contains("bad.npy"), "{e}");
    let e = read_npy_f32(dir.join("missing.npy"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.npy"), "{e}");
    // Hand-made f64, f16, int32, int64 and Fortran-order files.
    let write_raw = |name: &str, descr: &str, fortran: bool, shape: &str, data: &[u8]| {
        let mut h = format!(
            "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
            if fortran { "True" } else { "False" }
        );
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((h.len() as u16).to_le_bytes());
        b.extend(h.as_bytes());
        b.extend(data);
        let p = dir.join(name);
        std::fs::write(&p, b).unwrap();
        p
    };
    let vals = [1.5f64, -2.25, 3.0, 4.0, 5.5, -6.0];
    let f8: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    let p8 = write_raw("f8.npy", "<f8", false, "(2, 3)", &f8);
    let r = read_npy_f32(&p8).unwrap();
    assert_eq!(r.shape, vec![2, 3]);
    assert_eq!(r.data, vals.map(|v| v as f32).to_vec());
    let f2: Vec<u8> = vals
        .iter()
        .flat_map(|&v| half::f16::from_f64(v).to_le_bytes())
        .collect();
    let p2 = write_raw("f2.npy", "<f2", false, "(2, 3)", &f2);
    assert_eq!(
        read_npy_f32(&p2).unwrap().data,
        vals.map(|v| v as f32).to_vec()
    );
    // Fortran order: stored column-major, read back row-major.
    let colmajor = [vals[0], vals[3], vals[1], vals[4], vals[2], vals[5]];
    let ff: Vec<u8> = colmajor.iter().flat_map(|v| v.to_le_bytes()).collect();
    let pf = write_raw("ff.npy", "<f8", true, "(2, 3)", &ff);
    assert_eq!(
        read_npy_f32(&pf).unwrap().data,
        vals.map(|v| v as f32).to_vec()
    );
    let ids = [3i64, 0, 511, 512];
    let i4: Vec<u8> = ids.iter().flat_map(|&v| (v as i32).to_le_bytes()).collect();
    let i8b: Vec<u8> = ids.iter().flat_map(|&v| v.to_le_bytes()).collect();
    assert_eq!(
        read_npy_ids(write_raw("i4.npy", "<i4", false, "(1, 4)", &i4)).unwrap(),
        ids.to_vec()
    );
    assert_eq!(
        read_npy_ids(write_raw("i8.npy", "<i8", false, "(4,)", &i8b)).unwrap(),
        ids.to_vec()
    );
    let e = read_npy_f32(dir.join("i4.npy")).unwrap_err().to_string();
    assert!(e.contains("i4.npy") && e.contains("float"), "{e}");
    // Truncated data.
    let pt = write_raw("trunc.npy", "<f8", false, "(2, 3)", &f8[..20]);
    let e = read_npy_f32(&pt).unwrap_err().to_string();
    assert!(e.contains("trunc.npy") && e.contains("truncated"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bvh_round_trip_within_1cm() {
    let m = clip();
    let text = bvh::encode_bvh(&m, &BvhOptions::default()).unwrap();
    let file = parse_bvh(&text).unwrap();
    assert_eq!(file.num_joints(), 22);
    assert_eq!(file.frames.len(), 170);
    assert!((file.frame_time - 0.05).abs() < 1e-9);
    assert!(text.contains("Frame Time: 0.050000"));
    let root = &file.joints[0];
    assert_eq!(root.name, "pelvis");
    assert_eq!(
        root.channels,
        vec![
            Channel::Xposition,
            Channel::Yposition,
            Channel::Zposition,
            Channel::Zrotation,
            Channel::Yrotation,
            Channel::Xrotation
        ]
    );
    for j in &file.joints[1..] {
        assert_eq!(
            j.channels,
            vec![Channel::Zrotation, Channel::Yrotation, Channel::Xrotation],
            "{}",
            j.name
        );
    }
    // Leaves (feet, head, wrists) carry end sites; parents match the skeleton.
    let sk = Skeleton::humanml3d();
    for j in &file.joints {
        let s = sk
            .joint_index(&j.name)
            .unwrap_or_else(|| panic!("unknown joint {}", j.name));
        assert_eq!(
            j.parent
                .map(|p| sk.joint_index(&file.joints[p].name).unwrap()),
            sk.parent(s)
        );
        assert_eq!(
            j.end_sites.len(),
            usize::from(sk.children(s).is_empty()),
            "{}",
            j.name
        );
    }
    let fk = file.forward_kinematics();
    assert_eq!(fk.shape, vec![170, 22, 3]);
    let mut worst = (0.0f32, 0, 0);
    let mut per_joint = [0.0f32; 22];
    for t in 0..170 {
        for (k, j) in file.joints.iter().enumerate() {
            let s = sk.joint_index(&j.name).unwrap();
            let a = &fk.data[(t * 22 + k) * 3..][..3];
            let b = m.joint(t, s);
            let e = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            per_joint[s] = per_joint[s].max(e);
            if e > worst.0 {
                worst = (e, t, s);
            }
        }
    }
    println!(
        "BVH FK max error {:.4} cm at frame {} joint {}; per joint (cm): {:?}",
        worst.0 * 100.0,
        worst.1,
        sk.joint_names[worst.2],
        per_joint
            .iter()
            .map(|e| (e * 1e4).round() / 100.0)
            .collect::<Vec<_>>()
    );
    assert!(worst.0 < 0.01, "BVH FK error {} m", worst.0);
    // Bone-length spread of the clip, for the record.
    let spread = bone_length_spread(&m);
    println!(
        "012314 bone length spread (max - min over frames): worst {:.4} mm",
        spread * 1000.0
    );
    std::fs::write(Path::new(env!("CARGO_TARGET_TMPDIR")).join("motion_012314.bvh"), &text).unwrap();
}

/// Largest (max − min) over frames of any bone's length.
fn bone_length_spread(m: &Motion) -> f32 {
    let sk = &m.skeleton;
    let mut worst = 0.0f32;
    for j in 1..sk.num_joints() {
        let p = sk.parent(j).unwrap();
        let (mut lo, mut hi) = (f32::MAX, f32::MIN);
        for t in 0..m.num_frames() {
            let (a, b) = (m.joint(t, j), m.joint(t, p));
            let l = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            lo = lo.min(l);
            hi = hi.max(l);
        }
        worst = worst.max(hi - lo);
    }
    worst
}

/// Max distance between BVH forward kinematics and the motion's joints.
fn bvh_fk_error(m: &Motion, opts: &BvhOptions) -> f32 {
    let file = parse_bvh(&bvh::encode_bvh(m, opts).unwrap()).unwrap();
    let fk = file.forward_kinematics();
    let nj = m.num_joints();
    let mut worst = 0.0f32;
    for t in 0..m.num_frames() {
        for (k, j) in file.joints.iter().enumerate() {
            let s = m.skeleton.joint_index(&j.name).unwrap();
            let a = &fk.data[(t * nj + k) * 3..][..3];
            let b = m.joint(t, s);
            worst = worst.max(
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt(),
            );
        }
    }
    worst
}

#[test]
fn bvh_error_on_jittery_bone_lengths() {
    // Generated motions come from recover_from_ric on predicted features, so their bone lengths
    // wobble from frame to frame. Jitter every joint of the real clip by up to ±3 mm per axis.
    let mut m = clip();
    let mut rng = Rng::new(9);
    for v in m.joints.data.iter_mut() {
        *v += rng.range(-0.003, 0.003);
    }
    let spread = bone_length_spread(&m);
    // The clip's own rig (median lengths, aimed at the positions) reproduces them up to the
    // jitter of one bone.
    let own = BvhOptions {
        bone_lengths: bvh::BoneLengths::Median,
        ..Default::default()
    };
    let err = bvh_fk_error(&m, &own);
    println!(
        "jittered clip: bone length spread {:.2} mm, BVH FK max error {:.2} mm on its own rig",
        spread * 1000.0,
        err * 1000.0
    );
    assert!(err < 0.01, "{err}");
    assert!(
        err <= spread,
        "FK error {err} exceeds the bone length spread {spread}"
    );
    // The default, the fixed rig, retargets by bone directions: each bone's length error adds
    // up along its chain.
    let fixed = bvh_fk_error(&m, &BvhOptions::default());
    println!(
        "jittered clip on the fixed rig: BVH FK max error {:.2} mm",
        fixed * 1000.0
    );
    assert!(fixed < 0.02, "{fixed}");
    // 012314 itself has the fixed rig's lengths and shape: FK gives it back.
    let canon = bvh_fk_error(&clip(), &BvhOptions::default());
    println!(
        "012314 on the fixed rig: BVH FK max error {:.4} mm",
        canon * 1000.0
    );
    assert!(canon < 1e-4, "{canon}");
}

#[test]
fn bvh_kit_frame_time_and_parse_errors() {
    let f = {
        let mut rng = Rng::new(2);
        let mut f = rng.tensor(&[12, 251], 300.0);
        for i in 0..12 {
            f.data[i * 251] = 0.01;
        }
        f
    };
    let m = Motion::from_features(f).unwrap();
    let text = bvh::encode_bvh(&m, &BvhOptions::default()).unwrap();
    assert!(text.contains("Frame Time: 0.080000"));
    let file = parse_bvh(&text).unwrap();
    assert_eq!(file.num_joints(), 21);
    assert_eq!(file.frames.len(), 12);
    assert!(parse_bvh("HIERARCHY\nROOT a\n{\n OFFSET 0 0 x\n}")
        .unwrap_err()
        .to_string()
        .contains("number"));
    assert!(parse_bvh("").is_err());
}

#[test]
fn json_parses_back() {
    let m = clip();
    let s = encode_json(&m, "a person walks forward").unwrap();
    let doc: MotionJson = serde_json::from_str(&s).unwrap();
    assert_eq!(doc.fps, 20.0);
    assert_eq!(doc.joint_names.len(), 22);
    assert_eq!(doc.joint_names[0], "pelvis");
    assert_eq!(doc.parents, Skeleton::humanml3d().parents.to_vec());
    assert_eq!(doc.frames.len(), 170);
    assert_eq!(doc.text.as_deref(), Some("a person walks forward"));
    for t in [0, 77, 169] {
        for j in 0..22 {
            assert_eq!(doc.frames[t][j], m.joint(t, j));
        }
    }
    let v: serde_json::Value = serde_json::from_str(&encode_json(&m, "").unwrap()).unwrap();
    assert!(v.get("text").is_none());
    assert!(v.get("fps").is_some() && v.get("frames").is_some());
}

/// Decodes a GIF into full RGBA canvases, one per frame.
fn decode_gif(bytes: &[u8]) -> (u16, u16, Vec<Vec<u8>>, Vec<u16>) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(bytes).unwrap();
    let (w, h) = (dec.width(), dec.height());
    let mut canvas = vec![0u8; w as usize * h as usize * 4];
    let mut frames = vec![];
    let mut delays = vec![];
    while let Some(f) = dec.read_next_frame().unwrap() {
        for y in 0..f.height as usize {
            for x in 0..f.width as usize {
                let src = &f.buffer[(y * f.width as usize + x) * 4..][..4];
                if src[3] == 0 {
                    continue;
                }
                let (cx, cy) = (x + f.left as usize, y + f.top as usize);
                canvas[(cy * w as usize + cx) * 4..][..4].copy_from_slice(src);
            }
        }
        frames.push(canvas.clone());
        delays.push(f.delay);
    }
    (w, h, frames, delays)
}

fn write_png(path: &Path, w: usize, h: usize, rgb: &[u8]) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().unwrap().write_image_data(rgb).unwrap();
}

#[test]
fn gif_renders_fast_and_decodes() {
    let m = clip();
    let caption = "a person walks forward, turns around and walks back.";
    let t0 = Instant::now();
    let bytes = render_gif(&m, caption, &GifOptions::default()).unwrap();
    let dt170 = t0.elapsed();
    let (w, h, frames, delays) = decode_gif(&bytes);
    assert_eq!(frames.len(), 170);
    assert!(delays.iter().all(|&d| d == 5), "20 fps = 5 cs per frame");
    // Every frame shows the figure: red (right side) and blue (left side) chain pixels.
    for (t, f) in frames.iter().enumerate() {
        let red = f
            .chunks_exact(4)
            .filter(|p| p[0] > 150 && p[1] < 90 && p[2] < 90)
            .count();
        let blue = f
            .chunks_exact(4)
            .filter(|p| p[2] > 150 && p[0] < 90 && p[1] < 120)
            .count();
        let dark = f
            .chunks_exact(4)
            .filter(|p| p[0] < 60 && p[1] < 60 && p[2] < 60)
            .count();
        assert!(
            red > 30 && blue > 30 && dark > 30,
            "frame {t} looks blank: red {red}, blue {blue}, dark {dark}"
        );
    }
    assert_ne!(frames[0], frames[100]);
    // A 200-frame clip (the clip followed by its first 30 frames again).
    let mut d = m.joints.data.clone();
    d.extend_from_slice(&m.joints.data[..30 * 22 * 3]);
    let m200 = Motion::from_joints(
        Tensor::new(vec![200, 22, 3], d).unwrap(),
        Skeleton::humanml3d(),
    )
    .unwrap();
    let t1 = Instant::now();
    let bytes200 = render_gif(&m200, caption, &GifOptions::default()).unwrap();
    let dt200 = t1.elapsed();
    let (_, _, frames200, _) = decode_gif(&bytes200);
    assert_eq!(frames200.len(), 200);
    println!(
        "GIF {w}x{h}: 170 frames in {:.3}s ({} KiB), 200 frames in {:.3}s ({} KiB)",
        dt170.as_secs_f64(),
        bytes.len() / 1024,
        dt200.as_secs_f64(),
        bytes200.len() / 1024
    );
    assert!(dt200.as_secs_f64() < 10.0, "200 frames took {dt200:?}");
    // One frame as PNG for a human to look at.
    let r = Renderer::new(&m, caption, &GifOptions::default()).unwrap();
    let (fw, fh) = r.size();
    let rgb = r.frame_rgb(60);
    // The decoded (delta-encoded, palette-mapped) frame matches the rendered one.
    let diff: u64 = frames[60]
        .chunks_exact(4)
        .zip(rgb.chunks_exact(3))
        .map(|(d, s)| {
            (0..3)
                .map(|k| (d[k] as i32 - s[k] as i32).unsigned_abs() as u64)
                .sum::<u64>()
        })
        .sum();
    let mean = diff as f64 / (fw * fh * 3) as f64;
    println!("decoded frame 60 vs rendered RGB: mean abs diff {mean:.3}");
    assert!(mean < 2.0, "{mean}");
    for (t, rgb) in [(60, rgb), (150, r.frame_rgb(150))] {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("motion_frame{t}.png"));
        write_png(&out, fw, fh, &rgb);
        println!("frame {t} written to {}", out.display());
    }
    // Every glyph of the caption font, for a human to look at.
    let all: String = (32u8..127).map(|c| c as char).collect();
    let r = Renderer::new(
        &m,
        &format!("The quick brown fox jumps over the lazy dog. {all}"),
        &GifOptions::default(),
    )
    .unwrap();
    let rgb = r.frame_rgb(0);
    write_png(
        &Path::new(env!("CARGO_TARGET_TMPDIR")).join("motion_font.png"),
        fw,
        fh,
        &rgb,
    );
}

#[test]
fn export_dispatches_by_extension() {
    let dir = scratch("export");
    let m = clip();
    for ext in ["bvh", "npy", "json", "gif", "BVH"] {
        let p = dir.join(format!("out.{ext}"));
        export(&m, &p, "a person walks").unwrap();
        assert!(std::fs::metadata(&p).unwrap().len() > 100, "{ext}");
    }
    assert_eq!(read_npy_f32(dir.join("out.npy")).unwrap(), m.joints);
    let js = std::fs::read_to_string(dir.join("out.json")).unwrap();
    assert!(js.contains("\"text\":\"a person walks\""));
    assert!(std::fs::read(dir.join("out.gif"))
        .unwrap()
        .starts_with(b"GIF89a"));
    assert!(parse_bvh(&std::fs::read_to_string(dir.join("out.bvh")).unwrap()).is_ok());
    // Unknown extension: clear error listing the supported ones, nothing written.
    let e = export(&m, &dir.join("out.fbx"), "")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(".fbx")
            && e.contains(".bvh")
            && e.contains(".npy")
            && e.contains(".json")
            && e.contains(".gif"),
        "{e}"
    );
    let e = export(&m, &dir.join("noext"), "").unwrap_err().to_string();
    assert!(e.contains("supported"), "{e}");
    assert!(!dir.join("out.fbx").exists() && !dir.join("noext").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn unwritable_path_leaves_nothing_behind() {
    let dir = scratch("unwritable");
    let m = clip();
    // The parent "directory" is a regular file.
    let blocker = dir.join("file");
    std::fs::write(&blocker, b"x").unwrap();
    for ext in ["bvh", "npy", "json", "gif"] {
        let p = blocker.join(format!("out.{ext}"));
        let e = export(&m, &p, "").unwrap_err().to_string();
        assert!(e.contains("out."), "{e}");
    }
    // The target is an existing directory: the rename fails and the temporary file goes away.
    std::fs::create_dir(dir.join("taken.json")).unwrap();
    assert!(export(&m, &dir.join("taken.json"), "").is_err());
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, vec!["file".to_string(), "taken.json".to_string()]);
    assert_eq!(
        std::fs::read_dir(dir.join("taken.json")).unwrap().count(),
        0
    );
    // Invalid motions are refused before anything is written.
    let mut bad = m.clone();
    bad.joints.data[5] = f32::NAN;
    assert!(export(&bad, &dir.join("nan.bvh"), "").is_err());
    assert!(!dir.join("nan.bvh").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[derive(clap::Parser)]
struct JointsCli {
    #[command(flatten)]
    args: attt2m::cli::joints::JointsArgs,
}

fn parse_cli(argv: &[&str]) -> Result<attt2m::cli::joints::JointsArgs, clap::Error> {
    use clap::Parser;
    JointsCli::try_parse_from(std::iter::once("joints").chain(argv.iter().copied())).map(|c| c.args)
}

#[test]
fn cli_joints_writes_every_output() {
    let dir = scratch("cli");
    let feats = fixture("012314_features.npy");
    let (npy, bvh_p, gif_p) = (dir.join("j.npy"), dir.join("j.bvh"), dir.join("j.gif"));
    let args = parse_cli(&[
        "--features",
        feats.to_str().unwrap(),
        "--out",
        npy.to_str().unwrap(),
        "--out",
        bvh_p.to_str().unwrap(),
        "--out",
        gif_p.to_str().unwrap(),
        "--caption",
        "a person walks",
    ])
    .unwrap();
    assert_eq!(args.dataset, None);
    attt2m::cli::joints::run(&args).unwrap();
    let j = read_npy_f32(&npy).unwrap();
    assert!(max_abs(&j.data, &gt_joints().data) < 1e-5);
    assert!(bvh_p.exists() && gif_p.exists());

    // Normalised features with --mean/--std give the same joints.
    let mean = read_npy_f32(fixture("Mean.npy")).unwrap();
    let std = read_npy_f32(fixture("Std.npy")).unwrap();
    let norm = dir.join("norm.npy");
    write_npy_f32(&norm, &normalize(&features(), &mean, &std).unwrap()).unwrap();
    let out2 = dir.join("j2.json");
    let (m, s) = (fixture("Mean.npy"), fixture("Std.npy"));
    let args = parse_cli(&[
        "--features",
        norm.to_str().unwrap(),
        "--mean",
        m.to_str().unwrap(),
        "--std",
        s.to_str().unwrap(),
        "--dataset",
        "t2m",
        "--out",
        out2.to_str().unwrap(),
    ])
    .unwrap();
    attt2m::cli::joints::run(&args).unwrap();
    let doc = attt2m::io::motion::json::read_json(&out2).unwrap();
    let flat: Vec<f32> = doc.frames.iter().flatten().flatten().copied().collect();
    let err = max_abs(&flat, &gt_joints().data);
    assert!(err < 1e-4, "normalised round trip error {err}");

    // Wrong dataset, --mean without --std, unknown extension (nothing written), no --out.
    let e = attt2m::cli::joints::run(
        &parse_cli(&[
            "--features",
            feats.to_str().unwrap(),
            "--dataset",
            "kit",
            "--out",
            "x.npy",
        ])
        .unwrap(),
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("251"), "{e:#}");
    assert!(parse_cli(&["--features", "f.npy", "--mean", "m.npy", "--out", "x.npy"]).is_err());
    assert!(parse_cli(&["--features", "f.npy"]).is_err());
    assert!(parse_cli(&[
        "--features",
        "f.npy",
        "--dataset",
        "amass",
        "--out",
        "x.npy"
    ])
    .is_err());
    let bad = dir.join("ok.npy");
    let e = attt2m::cli::joints::run(
        &parse_cli(&[
            "--features",
            feats.to_str().unwrap(),
            "--out",
            bad.to_str().unwrap(),
            "--out",
            "x.fbx",
        ])
        .unwrap(),
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains(".gif"), "{e:#}");
    assert!(
        !bad.exists(),
        "nothing is written when one output is unsupported"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
