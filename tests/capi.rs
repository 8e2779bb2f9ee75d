//! The C ABI called as C calls it (through the `extern "C"` functions): status codes, the
//! per-thread last error, NULL arguments, cancellation, and the motion arrays (FK from rotations
//! and rest offsets reproduces the rig's positions). `.ci/run` also compiles and runs the C
//! example (examples/c/generate.c) against the shared library.

use attt2m::capi::*;
use std::ffi::{c_void, CStr, CString};
use std::ptr::{null, null_mut};

fn last_error() -> String {
    unsafe { CStr::from_ptr(attt2m_last_error()) }.to_string_lossy().into_owned()
}

fn bundle() -> CString {
    // In the target's scratch directory (not /tmp, where each run would leave 18 MB behind).
    let p = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("attt2m-capi-{}.safetensors", std::process::id()));
    let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 8, true);
    attt2m::io::weights::write_safetensors(&p, &t, &m).unwrap();
    CString::new(p.to_str().unwrap()).unwrap()
}

extern "C" fn cancel_at_3(step: u32, _total: u32, user: *mut c_void) -> i32 {
    unsafe { *(user as *mut u32) = step };
    (step >= 3) as i32
}

fn quat_mul(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz]
}

fn rotate(q: [f32; 4], v: [f32; 3]) -> [f32; 3] {
    let r = quat_mul(quat_mul(q, [v[0], v[1], v[2], 0.0]), [-q[0], -q[1], -q[2], q[3]]);
    [r[0], r[1], r[2]]
}

#[test]
fn the_c_abi_opens_generates_cancels_and_reports() {
    unsafe {
        let mut engine = null_mut();
        // A missing file: its status, the path in the message, no handle.
        let missing = CString::new("no/such/bundle.safetensors").unwrap();
        assert_eq!(attt2m_engine_open(missing.as_ptr(), null(), &mut engine), ATTT2M_ERR_NOT_FOUND);
        assert!(engine.is_null() && last_error().contains("no/such/bundle"), "{}", last_error());
        assert_eq!(attt2m_engine_open(null(), null(), &mut engine), ATTT2M_ERR_INVALID_ARGUMENT);
        let pth = CString::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/official/vqvae_t2m.pth")).unwrap();
        assert_eq!(attt2m_engine_open(pth.as_ptr(), null(), &mut engine), ATTT2M_ERR_NOT_A_BUNDLE);
        // A struct_size from an older header is refused, not read past.
        let b = bundle();
        let mut open = std::mem::zeroed::<attt2m_open_options>();
        assert_eq!(attt2m_engine_open(b.as_ptr(), &open, &mut engine), ATTT2M_ERR_INVALID_ARGUMENT);
        attt2m_open_options_default(&mut open);
        assert_eq!(attt2m_engine_open(b.as_ptr(), &open, &mut engine), ATTT2M_OK, "{}", last_error());
        // The engine holds the weights now.
        let _ = std::fs::remove_file(b.to_str().unwrap());
        assert_eq!(last_error(), "");
        assert_eq!(attt2m_engine_warm_up(engine), ATTT2M_OK);

        let text = CString::new("a person walks forward").unwrap();
        let mut opts = std::mem::zeroed::<attt2m_generate_options>();
        attt2m_generate_options_default(&mut opts);
        opts.seed = 4;
        opts.min_codes = 8;
        let mut step = 0u32;
        opts.progress = Some(cancel_at_3);
        opts.user_data = &mut step as *mut u32 as *mut c_void;
        let mut motion = null_mut();
        assert_eq!(attt2m_generate(engine, text.as_ptr(), &opts, &mut motion), ATTT2M_ERR_CANCELLED);
        assert!(motion.is_null());
        assert_eq!(step, 3);
        opts.progress = None;
        opts.max_codes = 1000;
        assert_eq!(attt2m_generate(engine, text.as_ptr(), &opts, &mut motion), ATTT2M_ERR_BAD_OPTION);
        assert!(last_error().contains("max"), "{}", last_error());
        opts.max_codes = 0;
        assert_eq!(attt2m_generate(engine, text.as_ptr(), &opts, &mut motion), ATTT2M_OK, "{}", last_error());

        let (frames, joints) = (attt2m_motion_frames(motion) as usize, attt2m_motion_joints(motion) as usize);
        assert_eq!(joints, 22);
        assert_eq!(frames, 4 * attt2m_motion_code_count(motion) as usize);
        assert!(attt2m_motion_code_count(motion) >= 8);
        assert_eq!(attt2m_motion_fps(motion), 20.0);
        let pos = std::slice::from_raw_parts(attt2m_motion_positions(motion), frames * joints * 3);
        let rot = std::slice::from_raw_parts(attt2m_motion_rotations(motion), frames * joints * 4);
        let root = std::slice::from_raw_parts(attt2m_motion_root_positions(motion), frames * 3);
        let rest = std::slice::from_raw_parts(attt2m_motion_rest_offsets(motion), joints * 3);
        let parents = std::slice::from_raw_parts(attt2m_motion_parents(motion), joints);
        assert_eq!(parents[0], -1);
        assert_eq!(CStr::from_ptr(attt2m_motion_joint_name(motion, 0)).to_str().unwrap(), "pelvis");
        assert!(attt2m_motion_joint_name(motion, joints as u32).is_null());
        // FK from the rotations and the fixed rig's rest offsets: every bone points where the
        // motion's own bone points (the rig has canonical lengths, so directions are compared).
        let mut worst = 0f32;
        for t in 0..frames {
            let q = |j: usize| [rot[(t * joints + j) * 4], rot[(t * joints + j) * 4 + 1], rot[(t * joints + j) * 4 + 2], rot[(t * joints + j) * 4 + 3]];
            let mut world = vec![[0f32; 4]; joints];
            let mut fk = vec![[0f32; 3]; joints];
            for j in 0..joints {
                let n = q(j).iter().map(|v| v * v).sum::<f32>().sqrt();
                assert!((n - 1.0).abs() < 1e-4, "|q| = {n}");
                if parents[j] < 0 {
                    world[j] = q(j);
                    fk[j] = [root[t * 3], root[t * 3 + 1], root[t * 3 + 2]];
                    continue;
                }
                let p = parents[j] as usize;
                assert!(p < j, "parents are topological");
                world[j] = quat_mul(world[p], q(j));
                let o = rotate(world[p], [rest[j * 3], rest[j * 3 + 1], rest[j * 3 + 2]]);
                fk[j] = [fk[p][0] + o[0], fk[p][1] + o[1], fk[p][2] + o[2]];
                let at = |k: usize, c: usize| pos[(t * joints + k) * 3 + c];
                let bone = [at(j, 0) - at(p, 0), at(j, 1) - at(p, 1), at(j, 2) - at(p, 2)];
                let (lb, lo) = (bone.iter().map(|v| v * v).sum::<f32>().sqrt(), o.iter().map(|v| v * v).sum::<f32>().sqrt());
                // A parent with one child aims its rotation at that bone; one with several (hips,
                // spine3) is a least-squares fit, which a noise motion does not satisfy.
                let single = parents.iter().filter(|&&c| c == p as i32).count() == 1;
                if single && lb > 1e-4 && lo > 1e-4 {
                    let cos = (bone[0] * o[0] + bone[1] * o[1] + bone[2] * o[2]) / (lb * lo);
                    worst = worst.max(cos.clamp(-1.0, 1.0).acos());
                }
            }
        }
        assert!(worst < 1e-3, "worst bone direction error {worst} rad");
        assert_eq!(attt2m_motion_segment_count(motion), 1);
        assert_eq!(std::slice::from_raw_parts(attt2m_motion_segment_frames(motion), 2), [0, frames as u32]);
        attt2m_motion_free(motion);

        // A long motion: 2 s + END decides + 1 s after three given codes, one window slide.
        let texts = [CString::new("a person walks").unwrap(), CString::new("a person waves").unwrap(), CString::new("a person sits").unwrap()];
        let segs = [
            attt2m_segment { text: texts[0].as_ptr(), seconds: 12.0 },
            attt2m_segment { text: texts[1].as_ptr(), seconds: 0.0 },
            attt2m_segment { text: texts[2].as_ptr(), seconds: 1.0 },
        ];
        let mut co = std::mem::zeroed::<attt2m_compose_options>();
        attt2m_compose_options_default(&mut co);
        assert_eq!(co.keep, 24);
        let prefix = [5u32, 6, 7];
        (co.prefix_codes, co.prefix_code_count) = (prefix.as_ptr(), 3);
        opts.max_codes = 10;
        assert_eq!(attt2m_compose(engine, segs.as_ptr(), 3, &opts, &co, &mut motion), ATTT2M_OK, "{}", last_error());
        let codes = std::slice::from_raw_parts(attt2m_motion_codes(motion), attt2m_motion_code_count(motion) as usize);
        assert_eq!(codes[..3], prefix);
        assert_eq!(attt2m_motion_segment_count(motion), 3);
        let f = std::slice::from_raw_parts(attt2m_motion_segment_frames(motion), 4);
        assert_eq!((f[0], f[1] - f[0], f[3] - f[2]), (12, 240, 20), "{f:?}");
        assert!((4..=40).contains(&(f[2] - f[1])), "{f:?}");
        assert_eq!(f[3], attt2m_motion_frames(motion));
        attt2m_motion_free(motion);
        // Bad segments and options are refused by name.
        let nan = [attt2m_segment { text: texts[0].as_ptr(), seconds: f32::NAN }];
        assert_eq!(attt2m_compose(engine, nan.as_ptr(), 1, null(), null(), &mut motion), ATTT2M_ERR_BAD_OPTION);
        assert!(motion.is_null() && last_error().contains("segment 0"), "{}", last_error());
        assert_eq!(attt2m_compose(engine, null(), 2, null(), null(), &mut motion), ATTT2M_ERR_INVALID_ARGUMENT);
        let no_text = [attt2m_segment { text: null(), seconds: 1.0 }];
        assert_eq!(attt2m_compose(engine, no_text.as_ptr(), 1, null(), null(), &mut motion), ATTT2M_ERR_INVALID_ARGUMENT);
        assert!(last_error().contains("segments[0].text"), "{}", last_error());
        co.keep = 50;
        assert_eq!(attt2m_compose(engine, segs.as_ptr(), 1, null(), &co, &mut motion), ATTT2M_ERR_BAD_OPTION);
        assert!(last_error().contains("keep"), "{}", last_error());
        co.keep = 24;
        let clip = vec![0.5f32; 40 * 100];
        (co.clip_features, co.clip_frames, co.clip_channels) = (clip.as_ptr(), 40, 100);
        assert_eq!(attt2m_compose(engine, segs.as_ptr(), 1, null(), &co, &mut motion), ATTT2M_ERR_INVALID_ARGUMENT, "both a prefix and a clip");
        co.prefix_code_count = 0;
        assert_eq!(attt2m_compose(engine, segs.as_ptr(), 1, null(), &co, &mut motion), ATTT2M_ERR_INVALID_INPUT);
        assert!(last_error().contains("clip_channels is 100") && last_error().contains("263"), "{}", last_error());
        // Counts past any memory are refused before a byte is read (none of these exist).
        (co.clip_frames, co.clip_channels) = (u32::MAX, 263);
        assert_eq!(attt2m_compose(engine, segs.as_ptr(), 1, null(), &co, &mut motion), ATTT2M_ERR_INVALID_INPUT);
        assert!(last_error().contains("clip_frames 4294967295") && last_error().contains("free memory"), "{}", last_error());
        (co.clip_frames, co.clip_channels) = (40, 100);
        // Greedy with a temperature or top-k would ignore them: refused by name.
        let kept = (opts.greedy, opts.temperature, opts.top_k);
        (opts.greedy, opts.temperature, opts.top_k) = (1, 0.5, 0);
        assert_eq!(attt2m_generate(engine, text.as_ptr(), &opts, &mut motion), ATTT2M_ERR_BAD_OPTION);
        assert!(last_error().contains("greedy") && last_error().contains("temperature 0.5"), "{}", last_error());
        // Messages name the C fields, not the command line's flags.
        (opts.greedy, opts.temperature, opts.top_k, opts.max_codes) = (kept.0, kept.1, kept.2, 100_000);
        assert_eq!(attt2m_generate(engine, text.as_ptr(), &opts, &mut motion), ATTT2M_ERR_BAD_OPTION);
        assert!(last_error().starts_with("attt2m_generate_options.max_codes: ") && !last_error().contains("--"), "{}", last_error());
        co.struct_size = 8;
        assert_eq!(attt2m_compose(engine, segs.as_ptr(), 1, null(), &co, &mut motion), ATTT2M_ERR_INVALID_ARGUMENT);
        // NULL handles are answered, not dereferenced.
        assert_eq!(attt2m_motion_frames(null()), 0);
        assert_eq!(attt2m_generate(null_mut(), text.as_ptr(), null(), &mut motion), ATTT2M_ERR_INVALID_ARGUMENT);
        attt2m_motion_free(null_mut());
        attt2m_engine_free(engine);
        attt2m_engine_free(null_mut());
    }
}
