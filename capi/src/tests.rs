//! The C ABI called as C calls it (through the `extern "C"` functions): status codes, the
//! per-thread last error, NULL arguments, cancellation, and the motion arrays (FK from rotations
//! and rest offsets reproduces the rig's positions); models and contexts, batches, re-entrancy,
//! struct sizes of older headers, phases, the log hook. `.ci/run` also compiles and runs the C
//! examples (examples/c/) against the shared and the static library, and a caller built against
//! an older header.

use crate::*;
use attt2m_rs as attt2m;
use std::ffi::{c_void, CStr, CString};
use std::ptr::{null, null_mut};

fn last_error() -> String {
    unsafe { CStr::from_ptr(attt2m_last_error()) }.to_string_lossy().into_owned()
}

fn bundle() -> CString {
    // In the target's scratch directory (not /tmp, where each run would leave 18 MB behind).
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let p = std::env::temp_dir().join(format!("attt2m-capi-{}-{n}.safetensors", std::process::id()));
    let (t, m) = attt2m::io::synth::synth_bundle(attt2m::io::bundle::Dataset::T2m, 8, true);
    attt2m::io::weights::write_safetensors(&p, &t, &m).unwrap();
    CString::new(p.to_str().unwrap()).unwrap()
}

extern "C" fn cancel_at_3(step: u32, _total: u32, user: *mut c_void) -> i32 {
    unsafe { *(user as *mut u32) = step };
    (step >= 3) as i32
}

fn seg(text: *const std::ffi::c_char, seconds: f32) -> attt2m_segment {
    attt2m_segment { struct_size: size_of::<attt2m_segment>() as u32, text, seconds }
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
        let pth = CString::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/official/vqvae_t2m.pth")).unwrap();
        assert_eq!(attt2m_engine_open(pth.as_ptr(), null(), &mut engine), ATTT2M_ERR_NOT_A_BUNDLE);
        // A struct_size below the first version's is refused, not read past.
        let b = bundle();
        let mut open = std::mem::zeroed::<attt2m_open_options>();
        assert_eq!(attt2m_engine_open(b.as_ptr(), &open, &mut engine), ATTT2M_ERR_INVALID_ARGUMENT);
        assert!(last_error().contains("attt2m_open_options.struct_size is 0"), "{}", last_error());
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
        let segs = [seg(texts[0].as_ptr(), 12.0), seg(texts[1].as_ptr(), 0.0), seg(texts[2].as_ptr(), 1.0)];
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
        let nan = [seg(texts[0].as_ptr(), f32::NAN)];
        assert_eq!(attt2m_compose(engine, nan.as_ptr(), 1, null(), null(), &mut motion), ATTT2M_ERR_BAD_OPTION);
        assert!(motion.is_null() && last_error().contains("segment 0"), "{}", last_error());
        assert_eq!(attt2m_compose(engine, null(), 2, null(), null(), &mut motion), ATTT2M_ERR_INVALID_ARGUMENT);
        let no_text = [seg(null(), 1.0)];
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

/// The generate options as the 0.1 header declared them (no `on_progress`): what a program
/// built against that header passes.
#[repr(C)]
struct GenerateOptionsV01 {
    struct_size: u32,
    seed: u64,
    min_codes: u32,
    max_codes: u32,
    temperature: f32,
    top_k: u32,
    greedy: i32,
    progress: Option<ProgressFn>,
    user_data: *mut c_void,
}

/// The open options of the 0.1 header (no `dtype`, no `use_environment`).
#[repr(C)]
struct OpenOptionsV01 {
    struct_size: u32,
    adapter: *const std::ffi::c_char,
    f16: i32,
    tokenizer: *const std::ffi::c_char,
}

fn codes_of(m: *const attt2m_motion) -> Vec<u32> {
    unsafe { std::slice::from_raw_parts(attt2m_motion_codes(m), attt2m_motion_code_count(m) as usize).to_vec() }
}

fn opts_with(seed: u64, max: u32) -> attt2m_generate_options {
    let mut o = generate_defaults();
    (o.seed, o.max_codes) = (seed, max);
    o
}

/// Re-enters its own context from the progress callback: must be BUSY, at once.
extern "C" fn reenter(_: u32, _: u32, user: *mut c_void) -> i32 {
    unsafe {
        let (ctx, status) = &mut *(user as *mut (*mut attt2m_context, i32));
        let t = CString::new("a person jumps").unwrap();
        let mut m = null_mut();
        *status = attt2m_context_generate(*ctx, t.as_ptr(), null(), &mut m);
        attt2m_motion_free(m);
    }
    0
}

extern "C" fn record_phase(p: *const attt2m_progress, user: *mut c_void) -> i32 {
    let (p, seen) = unsafe { (&*p, &mut *(user as *mut Vec<(i32, u32, u32)>)) };
    seen.push((p.phase, p.step, p.steps));
    0
}

extern "C" fn cancel_load_at_2(p: *const attt2m_progress, user: *mut c_void) -> i32 {
    let (p, seen) = unsafe { (&*p, &mut *(user as *mut Vec<(i32, u32, u32)>)) };
    seen.push((p.phase, p.step, p.steps));
    (p.step >= 2) as i32
}

extern "C" fn cancel_in_text(p: *const attt2m_progress, _: *mut c_void) -> i32 {
    let p = unsafe { &*p };
    (p.phase == ATTT2M_PHASE_TEXT && p.step == 1) as i32
}

extern "C" fn collect_log(level: i32, msg: *const std::ffi::c_char, user: *mut c_void) {
    let seen = unsafe { &*(user as *const std::sync::Mutex<Vec<(i32, String)>>) };
    seen.lock().unwrap().push((level, unsafe { CStr::from_ptr(msg) }.to_string_lossy().into_owned()));
}

#[test]
fn models_contexts_batches_versions_and_phases() {
    unsafe {
        let b = bundle();
        let mut model = null_mut();
        assert_eq!(attt2m_model_open(b.as_ptr(), null(), &mut model), ATTT2M_OK, "{}", last_error());
        let _ = std::fs::remove_file(b.to_str().unwrap());
        // What the model makes.
        let mut info = std::mem::zeroed::<attt2m_model_info>();
        assert_eq!(attt2m_model_get_info(model, &mut info), ATTT2M_ERR_INVALID_ARGUMENT, "struct_size 0");
        info.struct_size = size_of::<attt2m_model_info>() as u32;
        assert_eq!(attt2m_model_get_info(model, &mut info), ATTT2M_OK);
        assert_eq!(CStr::from_ptr(info.dataset).to_str().unwrap(), "t2m");
        assert_eq!(CStr::from_ptr(info.dtype).to_str().unwrap(), "f32");
        assert_eq!((info.fps, info.joints, info.frames_per_code, info.units_per_meter), (20.0, 22, 4, 1.0));
        assert!(info.max_codes >= 8, "{}", info.max_codes);

        // Two contexts on one model, from two threads at once: each what it gives alone.
        let (mut a, mut c) = (null_mut(), null_mut());
        assert_eq!(attt2m_context_new(model, &mut a), ATTT2M_OK);
        assert_eq!(attt2m_context_new(model, &mut c), ATTT2M_OK);
        let texts = [CString::new("a person walks").unwrap(), CString::new("a person waves").unwrap(), CString::new("a person sits").unwrap()];
        let alone: Vec<Vec<u32>> = (0..3)
            .map(|k| {
                let mut m = null_mut();
                assert_eq!(attt2m_context_generate(a, texts[k].as_ptr(), &opts_with(k as u64 + 1, 6 + k as u32), &mut m), ATTT2M_OK, "{}", last_error());
                let v = codes_of(m);
                attt2m_motion_free(m);
                v
            })
            .collect();
        let (pa, pc) = (a as usize, c as usize);
        let run = |ctx: usize, k: usize| {
            let t = CString::new(["a person walks", "a person waves", "a person sits"][k]).unwrap();
            let mut m = null_mut();
            assert_eq!(attt2m_context_generate(ctx as *mut attt2m_context, t.as_ptr(), &opts_with(k as u64 + 1, 6 + k as u32), &mut m), ATTT2M_OK, "{}", last_error());
            let v = codes_of(m);
            attt2m_motion_free(m);
            v
        };
        let t1 = std::thread::spawn(move || run(pa, 0));
        let t2 = std::thread::spawn(move || run(pc, 1));
        assert_eq!((t1.join().unwrap(), t2.join().unwrap()), (alone[0].clone(), alone[1].clone()), "concurrent contexts give what each gives alone");

        // A batch: each row its own options, the same motions as alone; NULL options allowed.
        let ptrs: Vec<*const std::ffi::c_char> = texts.iter().map(|t| t.as_ptr()).collect();
        let per = [opts_with(1, 6), opts_with(2, 7), opts_with(3, 8)];
        let mut out = [null_mut(); 3];
        assert_eq!(attt2m_context_generate_batch(c, ptrs.as_ptr(), per.as_ptr(), 3, out.as_mut_ptr()), ATTT2M_OK, "{}", last_error());
        assert_eq!(out.iter().map(|&m| codes_of(m)).collect::<Vec<_>>(), alone, "a batch row is what the text gives alone");
        out.iter().for_each(|&m| attt2m_motion_free(m));
        assert_eq!(attt2m_context_generate_batch(c, ptrs.as_ptr(), null(), 3, out.as_mut_ptr()), ATTT2M_OK, "{}", last_error());
        out.iter().for_each(|&m| attt2m_motion_free(m));
        // A bad row fails the batch, naming it, with every output NULL.
        let empty = CString::new("  ").unwrap();
        let bad = [ptrs[0], empty.as_ptr(), ptrs[2]];
        assert_eq!(attt2m_context_generate_batch(c, bad.as_ptr(), null(), 3, out.as_mut_ptr()), ATTT2M_ERR_INVALID_INPUT);
        assert!(out.iter().all(|m| m.is_null()) && last_error().contains("prompt 1"), "{}", last_error());
        let mut m = null_mut();
        assert_eq!(attt2m_context_generate(c, empty.as_ptr(), null(), &mut m), ATTT2M_ERR_INVALID_INPUT, "whitespace only");
        let none = CString::new("").unwrap();
        assert_eq!(attt2m_context_generate(c, none.as_ptr(), null(), &mut m), ATTT2M_ERR_INVALID_INPUT, "empty");

        // Re-entering a context from its own callback: BUSY at once, and the outer call ends.
        let mut state: (*mut attt2m_context, i32) = (c, 1);
        let mut o = opts_with(1, 6);
        (o.progress, o.user_data) = (Some(reenter as ProgressFn), &mut state as *mut _ as *mut c_void);
        assert_eq!(attt2m_context_generate(c, ptrs[0], &o, &mut m), ATTT2M_OK, "{}", last_error());
        assert_eq!(state.1, ATTT2M_ERR_BUSY);
        assert_eq!(codes_of(m), alone[0]);
        attt2m_motion_free(m);

        // Options from the 0.1 header (shorter structs): accepted, the newer fields defaulted.
        let old = GenerateOptionsV01 { struct_size: size_of::<GenerateOptionsV01>() as u32, seed: 1, min_codes: 1, max_codes: 6, temperature: 1.0, top_k: 0, greedy: 0, progress: None, user_data: null_mut() };
        assert!(size_of::<GenerateOptionsV01>() < size_of::<attt2m_generate_options>());
        assert_eq!(attt2m_context_generate(c, ptrs[0], &old as *const _ as *const attt2m_generate_options, &mut m), ATTT2M_OK, "{}", last_error());
        assert_eq!(codes_of(m), alone[0]);
        attt2m_motion_free(m);
        let mut short = old;
        short.struct_size = 8;
        assert_eq!(attt2m_context_generate(c, ptrs[0], &short as *const _ as *const attt2m_generate_options, &mut m), ATTT2M_ERR_INVALID_ARGUMENT);
        assert!(last_error().contains("below the first version's"), "{}", last_error());
        let b = bundle();
        let open_old = OpenOptionsV01 { struct_size: size_of::<OpenOptionsV01>() as u32, adapter: null(), f16: 1, tokenizer: null() };
        let mut m16 = null_mut();
        assert_eq!(attt2m_model_open(b.as_ptr(), &open_old as *const _ as *const attt2m_open_options, &mut m16), ATTT2M_OK, "{}", last_error());
        assert_eq!(attt2m_model_get_info(m16, &mut info), ATTT2M_OK);
        assert_eq!(CStr::from_ptr(info.dtype).to_str().unwrap(), "f16", "f16 = 1 of the old struct");
        attt2m_model_free(m16);
        let mut o = generate_defaults();
        let _ = o;
        let mut oo = open_defaults();
        let junk = CString::new("bf16").unwrap();
        oo.dtype = junk.as_ptr();
        assert_eq!(attt2m_model_open(b.as_ptr(), &oo, &mut m16), ATTT2M_ERR_INVALID_ARGUMENT);
        assert!(last_error().contains("dtype is \"bf16\""), "{}", last_error());

        // The load reports its progress, and a non-zero return cancels it.
        let mut loads: Vec<(i32, u32, u32)> = Vec::new();
        oo.dtype = null();
        (oo.on_progress, oo.user_data) = (Some(record_phase as OnProgressFn), &mut loads as *mut _ as *mut c_void);
        assert_eq!(attt2m_model_open(b.as_ptr(), &oo, &mut m16), ATTT2M_OK, "{}", last_error());
        attt2m_model_free(m16);
        assert!(loads.len() > 3 && loads.iter().all(|l| l.0 == ATTT2M_PHASE_LOAD) && loads.windows(2).all(|w| w[0].1 <= w[1].1), "{loads:?}");
        let total = loads[0].2;
        assert!(total >= 10 && loads.last().unwrap().1 + 1 >= total, "{loads:?}");
        loads.clear();
        oo.on_progress = Some(cancel_load_at_2 as OnProgressFn);
        assert_eq!(attt2m_model_open(b.as_ptr(), &oo, &mut m16), ATTT2M_ERR_CANCELLED);
        assert!(m16.is_null() && loads.last().unwrap().1 >= 2 && loads[..loads.len() - 1].iter().all(|l| l.1 < 2), "cancelled at the first report past 2 MB: {loads:?}");
        oo.on_progress = None;

        // The library's log records reach the callback: the environment asked for, with a tune
        // cache there that cannot be read (a warning, not a failure).
        let logs = std::sync::Mutex::new(Vec::<(i32, String)>::new());
        attt2m_set_log_callback(Some(collect_log), &logs as *const _ as *mut c_void);
        let cache = std::env::temp_dir().join(format!("attt2m-capi-tune-{}.json", std::process::id()));
        std::fs::write(&cache, b"{ not json").unwrap();
        std::env::set_var("ATTT2M_TUNE_CACHE", &cache);
        oo.dtype = null();
        oo.use_environment = 1;
        assert_eq!(attt2m_model_open(b.as_ptr(), &oo, &mut m16), ATTT2M_OK, "{}", last_error());
        std::env::remove_var("ATTT2M_TUNE_CACHE");
        attt2m_set_log_callback(None, null_mut());
        let _ = std::fs::remove_file(&cache);
        let _ = std::fs::remove_file(b.to_str().unwrap());
        attt2m_model_free(m16);
        assert!(logs.lock().unwrap().iter().any(|(l, m)| *l == ATTT2M_LOG_WARN && m.contains("tune cache")), "{:?}", logs.lock().unwrap());

        // Every phase reported, in order; a cancel within CLIP stops there.
        let mut seen: Vec<(i32, u32, u32)> = Vec::new();
        o = opts_with(1, 6);
        (o.on_progress, o.user_data) = (Some(record_phase as OnProgressFn), &mut seen as *mut _ as *mut c_void);
        assert_eq!(attt2m_context_generate(c, ptrs[0], &o, &mut m), ATTT2M_OK, "{}", last_error());
        assert_eq!(codes_of(m), alone[0], "watched, the same motion");
        attt2m_motion_free(m);
        let mut order: Vec<i32> = seen.iter().map(|s| s.0).collect();
        order.dedup();
        assert_eq!(order, [ATTT2M_PHASE_TOKENIZE, ATTT2M_PHASE_TEXT, ATTT2M_PHASE_SAMPLING, ATTT2M_PHASE_DECODE], "{seen:?}");
        o.on_progress = Some(cancel_in_text as OnProgressFn);
        assert_eq!(attt2m_context_generate(c, ptrs[0], &o, &mut m), ATTT2M_ERR_CANCELLED);
        assert!(m.is_null());

        // A continuation's new frames only: the tail of the whole motion, the same numbers.
        let segs = [seg(ptrs[1], 2.0)];
        let mut co = compose_defaults();
        let prefix = [5u32, 6, 7, 8];
        (co.prefix_codes, co.prefix_code_count) = (prefix.as_ptr(), 4);
        let (mut whole, mut tail) = (null_mut(), null_mut());
        assert_eq!(attt2m_context_compose(c, segs.as_ptr(), 1, null(), &co, &mut whole), ATTT2M_OK, "{}", last_error());
        co.new_frames_only = 1;
        assert_eq!(attt2m_context_compose(c, segs.as_ptr(), 1, null(), &co, &mut tail), ATTT2M_OK, "{}", last_error());
        let (fw, ft) = (attt2m_motion_frames(whole) as usize, attt2m_motion_frames(tail) as usize);
        assert_eq!((fw, ft), (16 + 40, 40));
        let pos = |m: *const attt2m_motion, n: usize| std::slice::from_raw_parts(attt2m_motion_positions(m), n * 22 * 3).to_vec();
        assert_eq!(pos(tail, ft)[..], pos(whole, fw)[16 * 66..]);
        let yaw = |m: *const attt2m_motion, n: usize| std::slice::from_raw_parts(attt2m_motion_root_yaws(m), n).to_vec();
        assert_eq!(yaw(tail, ft)[..], yaw(whole, fw)[16..]);
        assert_eq!(codes_of(tail)[..], codes_of(whole)[4..]);
        assert_eq!(std::slice::from_raw_parts(attt2m_motion_segment_frames(tail), 2), [0, 40]);
        attt2m_motion_free(whole);
        attt2m_motion_free(tail);

        // Warm-up for batch sizes; the model outlives its handle while a context holds it.
        let sizes = [1u32, 3];
        assert_eq!(attt2m_context_warm_up(a, sizes.as_ptr(), 2), ATTT2M_OK, "{}", last_error());
        assert_eq!(attt2m_context_warm_up(a, sizes.as_ptr(), 0), ATTT2M_OK);
        let zero = [0u32];
        assert_eq!(attt2m_context_warm_up(a, zero.as_ptr(), 1), ATTT2M_ERR_INVALID_ARGUMENT);
        attt2m_model_free(model);
        assert_eq!(attt2m_context_generate(a, ptrs[0], &opts_with(1, 6), &mut m), ATTT2M_OK, "{}", last_error());
        assert_eq!(codes_of(m), alone[0]);
        attt2m_motion_free(m);
        attt2m_context_free(a);
        attt2m_context_free(c);
        attt2m_context_free(null_mut());
    }
}

/// The `_init` functions write exactly the caller's size; the 0.1 `_default` symbols the first
/// version's fields only.
#[test]
fn defaults_never_write_past_the_callers_struct() {
    unsafe {
        let mut buf = [0xAAu8; 256];
        attt2m_generate_options_default(buf.as_mut_ptr() as *mut attt2m_generate_options);
        assert_eq!(u32::from_ne_bytes(buf[..4].try_into().unwrap()) as usize, GENERATE_OPTIONS_V1);
        assert!(buf[GENERATE_OPTIONS_V1..].iter().all(|&b| b == 0xAA), "nothing past the first version's fields");
        let mut buf = [0xAAu8; 256];
        attt2m_generate_options_init(buf.as_mut_ptr() as *mut attt2m_generate_options, 40);
        assert_eq!(u32::from_ne_bytes(buf[..4].try_into().unwrap()), 40);
        assert!(buf[40..].iter().all(|&b| b == 0xAA));
        let mut o = std::mem::zeroed::<attt2m_generate_options>();
        attt2m_generate_options_init(&mut o, size_of::<attt2m_generate_options>());
        assert_eq!(o.struct_size as usize, size_of::<attt2m_generate_options>());
        assert!(o.on_progress.is_none() && o.temperature == 1.0);
        let mut buf = [0xAAu8; 256];
        attt2m_open_options_init(buf.as_mut_ptr() as *mut attt2m_open_options, 1000);
        assert_eq!(u32::from_ne_bytes(buf[..4].try_into().unwrap()) as usize, size_of::<attt2m_open_options>(), "a newer caller's larger struct: ours is written");
        attt2m_compose_options_default(buf.as_mut_ptr() as *mut attt2m_compose_options);
        assert_eq!(u32::from_ne_bytes(buf[..4].try_into().unwrap()) as usize, COMPOSE_OPTIONS_V1);
    }
}

/// The header's version and ABI macros are the library's.
#[test]
fn the_header_states_this_version_and_abi() {
    let h = include_str!("../../include/attt2m.h");
    let def = |name: &str| h.lines().find_map(|l| l.strip_prefix(&format!("#define {name} "))).and_then(|v| v.split_whitespace().next()).unwrap().to_string();
    let version = format!("{}.{}.{}", def("ATTT2M_VERSION_MAJOR"), def("ATTT2M_VERSION_MINOR"), def("ATTT2M_VERSION_PATCH"));
    assert_eq!(version, env!("CARGO_PKG_VERSION"));
    assert_eq!(unsafe { CStr::from_ptr(attt2m_version()) }.to_str().unwrap(), version);
    assert_eq!(def("ATTT2M_ABI_VERSION").parse::<u32>().unwrap(), attt2m_abi_version());
    assert_eq!(def("ATTT2M_ERR_BUSY"), format!("({ATTT2M_ERR_BUSY})"));
}
