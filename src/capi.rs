//! The C ABI declared in `include/attt2m.h`: an engine handle, a motion handle, status codes
//! from [`crate::ErrorKind`], a per-thread last-error message. Every entry point catches panics
//! (none crosses into C) and checks its pointers.

#![allow(non_camel_case_types)] // C names, as the header spells them
#![allow(clippy::missing_safety_doc)] // the header documents each function's contract

use crate::backend::GpuBackend;
use crate::engine::{ComposeOptions, Engine, EngineOptions, GenerateOptions, Hooks, Length, Prefix, Segment};
use crate::model::sampler::SampleOptions;
use crate::{Error, ErrorKind};
use std::cell::RefCell;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;

/// Status codes (the header's `ATTT2M_*`).
pub const ATTT2M_OK: c_int = 0;
pub const ATTT2M_ERR_INVALID_ARGUMENT: c_int = -1;
pub const ATTT2M_ERR_NOT_FOUND: c_int = -2;
pub const ATTT2M_ERR_NOT_A_BUNDLE: c_int = -3;
pub const ATTT2M_ERR_CORRUPT_FILE: c_int = -4;
pub const ATTT2M_ERR_BAD_TOKENIZER: c_int = -5;
pub const ATTT2M_ERR_BAD_OPTION: c_int = -6;
pub const ATTT2M_ERR_INVALID_INPUT: c_int = -7;
pub const ATTT2M_ERR_OUT_OF_MEMORY: c_int = -8;
pub const ATTT2M_ERR_DEVICE_LOST: c_int = -9;
pub const ATTT2M_ERR_NO_ADAPTER: c_int = -10;
pub const ATTT2M_ERR_GPU: c_int = -11;
pub const ATTT2M_ERR_IO: c_int = -12;
pub const ATTT2M_ERR_CANCELLED: c_int = -13;
pub const ATTT2M_ERR_INTERNAL: c_int = -14;

fn code(kind: ErrorKind) -> c_int {
    match kind {
        ErrorKind::NotFound => ATTT2M_ERR_NOT_FOUND,
        ErrorKind::NotABundle => ATTT2M_ERR_NOT_A_BUNDLE,
        ErrorKind::CorruptFile => ATTT2M_ERR_CORRUPT_FILE,
        ErrorKind::BadTokenizer => ATTT2M_ERR_BAD_TOKENIZER,
        ErrorKind::BadOption => ATTT2M_ERR_BAD_OPTION,
        ErrorKind::InvalidInput => ATTT2M_ERR_INVALID_INPUT,
        ErrorKind::OutOfMemory => ATTT2M_ERR_OUT_OF_MEMORY,
        ErrorKind::DeviceLost => ATTT2M_ERR_DEVICE_LOST,
        ErrorKind::NoAdapter => ATTT2M_ERR_NO_ADAPTER,
        ErrorKind::Gpu => ATTT2M_ERR_GPU,
        ErrorKind::Io => ATTT2M_ERR_IO,
        ErrorKind::Cancelled | ErrorKind::Interrupted => ATTT2M_ERR_CANCELLED,
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(msg: &str) {
    let c = CString::new(msg.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// A failed call: its status code and message.
struct Failure(c_int, String);

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        match e {
            Error::BadOption { option, msg } => Failure(ATTT2M_ERR_BAD_OPTION, c_option_message(option, &msg)),
            e => Failure(code(e.kind()), e.to_string()),
        }
    }
}

/// The library's option names and the command line's flags in a message, as C spells them.
const C_OPTIONS: [(&str, &str, &str); 7] = [
    ("temperature", "--temperature", "attt2m_generate_options.temperature"),
    ("max_tokens", "--max-tokens", "attt2m_generate_options.max_codes"),
    ("min_tokens", "--min-tokens", "attt2m_generate_options.min_codes"),
    ("top_k", "--top-k", "attt2m_generate_options.top_k"),
    ("greedy", "--greedy", "attt2m_generate_options.greedy"),
    ("keep", "--keep", "attt2m_compose_options.keep"),
    ("length", "--compose", "attt2m_segment.seconds"),
];

fn c_option_message(option: &str, msg: &str) -> String {
    let mut m = msg.to_string();
    for (_, flag, field) in C_OPTIONS {
        m = m.replace(&format!(" ({flag})"), "").replace(flag, field);
    }
    match C_OPTIONS.iter().find(|(o, _, _)| *o == option) {
        Some((_, _, field)) if !m.starts_with(field) => format!("{field}: {m}"),
        _ => m,
    }
}

fn invalid(msg: impl Into<String>) -> Failure {
    Failure(ATTT2M_ERR_INVALID_ARGUMENT, msg.into())
}

/// Runs an entry point: clears the last error, maps failures and panics to status codes.
fn guard(f: impl FnOnce() -> Result<(), Failure>) -> c_int {
    set_last_error("");
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => ATTT2M_OK,
        Ok(Err(Failure(code, msg))) => {
            set_last_error(&msg);
            code
        }
        Err(p) => {
            let what = p.downcast_ref::<String>().map(String::as_str).or_else(|| p.downcast_ref::<&str>().copied()).unwrap_or("a panic");
            set_last_error(&format!("internal error: {what}"));
            ATTT2M_ERR_INTERNAL
        }
    }
}

/// A C string argument as UTF-8 (`what` names it in errors); NULL where `optional`.
unsafe fn text<'a>(p: *const c_char, what: &str, optional: bool) -> Result<Option<&'a str>, Failure> {
    if p.is_null() {
        return if optional { Ok(None) } else { Err(invalid(format!("{what} is NULL"))) };
    }
    CStr::from_ptr(p).to_str().map(Some).map_err(|_| invalid(format!("{what} is not UTF-8")))
}

/// `attt2m_engine`: one loaded model on one device; calls are serialized.
pub struct attt2m_engine {
    engine: Mutex<Engine<GpuBackend>>,
}

/// `attt2m_motion`: a generated motion's arrays, owned by the handle.
pub struct attt2m_motion {
    frames: u32,
    joints: u32,
    fps: f32,
    positions: Vec<f32>,
    rotations: Vec<f32>,
    root_positions: Vec<f32>,
    root_yaws: Vec<f32>,
    rest_offsets: Vec<f32>,
    parents: Vec<i32>,
    names: Vec<CString>,
    codes: Vec<u32>,
    /// Each segment's first frame, then the last frame + 1.
    segment_frames: Vec<u32>,
}

#[repr(C)]
pub struct attt2m_open_options {
    pub struct_size: u32,
    pub adapter: *const c_char,
    pub f16: c_int,
    pub tokenizer: *const c_char,
}

#[repr(C)]
pub struct attt2m_generate_options {
    pub struct_size: u32,
    pub seed: u64,
    pub min_codes: u32,
    pub max_codes: u32,
    pub temperature: f32,
    pub top_k: u32,
    pub greedy: c_int,
    pub progress: Option<extern "C" fn(step: u32, total: u32, user_data: *mut c_void) -> c_int>,
    pub user_data: *mut c_void,
}

#[repr(C)]
pub struct attt2m_segment {
    pub text: *const c_char,
    pub seconds: f32,
}

#[repr(C)]
pub struct attt2m_compose_options {
    pub struct_size: u32,
    pub keep: u32,
    pub prefix_codes: *const u32,
    pub prefix_code_count: u32,
    pub clip_features: *const f32,
    pub clip_frames: u32,
    pub clip_channels: u32,
}

#[no_mangle]
pub extern "C" fn attt2m_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

#[no_mangle]
pub extern "C" fn attt2m_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_open_options_default(opts: *mut attt2m_open_options) {
    if let Some(o) = opts.as_mut() {
        *o = attt2m_open_options { struct_size: size_of::<attt2m_open_options>() as u32, adapter: std::ptr::null(), f16: 0, tokenizer: std::ptr::null() };
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_generate_options_default(opts: *mut attt2m_generate_options) {
    if let Some(o) = opts.as_mut() {
        let d = SampleOptions::default();
        *o = attt2m_generate_options {
            struct_size: size_of::<attt2m_generate_options>() as u32,
            seed: d.seed,
            min_codes: d.min_tokens as u32,
            max_codes: 0,
            temperature: d.temperature,
            top_k: d.top_k as u32,
            greedy: 0,
            progress: None,
            user_data: std::ptr::null_mut(),
        };
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_engine_open(bundle_path: *const c_char, opts: *const attt2m_open_options, out: *mut *mut attt2m_engine) -> c_int {
    guard(|| {
        if out.is_null() {
            return Err(invalid("attt2m_engine_open: out is NULL"));
        }
        *out = std::ptr::null_mut();
        let path = text(bundle_path, "bundle_path", false)?.unwrap_or_default();
        let mut options = EngineOptions::default();
        if let Some(o) = opts.as_ref() {
            if (o.struct_size as usize) < size_of::<attt2m_open_options>() {
                return Err(invalid("attt2m_open_options.struct_size is too small: fill it with attt2m_open_options_default"));
            }
            options.adapter = text(o.adapter, "opts->adapter", true)?.map(String::from);
            options.f16 = o.f16 != 0;
            options.tokenizer = text(o.tokenizer, "opts->tokenizer", true)?.map(Into::into);
        }
        let engine = Engine::open(path.as_ref(), &options)?;
        *out = Box::into_raw(Box::new(attt2m_engine { engine: Mutex::new(engine) }));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_engine_free(engine: *mut attt2m_engine) {
    if !engine.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(engine))));
    }
}

fn lock(engine: &attt2m_engine) -> std::sync::MutexGuard<'_, Engine<GpuBackend>> {
    // A panic inside a call was caught and reported; the engine itself is still whole.
    engine.engine.lock().unwrap_or_else(|p| p.into_inner())
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_engine_warm_up(engine: *mut attt2m_engine) -> c_int {
    guard(|| {
        let e = engine.as_ref().ok_or_else(|| invalid("engine is NULL"))?;
        lock(e).warm_up(1)?;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_compose_options_default(opts: *mut attt2m_compose_options) {
    if let Some(o) = opts.as_mut() {
        *o = attt2m_compose_options {
            struct_size: size_of::<attt2m_compose_options>() as u32,
            keep: crate::engine::DEFAULT_KEEP as u32,
            prefix_codes: std::ptr::null(),
            prefix_code_count: 0,
            clip_features: std::ptr::null(),
            clip_frames: 0,
            clip_channels: 0,
        };
    }
}

/// The generate options at `opts` (or the defaults), their struct size checked.
unsafe fn generate_options(opts: *const attt2m_generate_options, d: &mut std::mem::MaybeUninit<attt2m_generate_options>) -> Result<&attt2m_generate_options, Failure> {
    attt2m_generate_options_default(d.as_mut_ptr());
    match opts.as_ref() {
        Some(o) if (o.struct_size as usize) < size_of::<attt2m_generate_options>() => {
            Err(invalid("attt2m_generate_options.struct_size is too small: fill it with attt2m_generate_options_default"))
        }
        Some(o) => Ok(o),
        None => Ok(&*d.as_ptr()),
    }
}

fn sampling(o: &attt2m_generate_options) -> SampleOptions {
    SampleOptions {
        greedy: o.greedy != 0,
        seed: o.seed,
        temperature: o.temperature,
        top_k: o.top_k as usize,
        min_tokens: o.min_codes as usize,
        max_tokens: (o.max_codes > 0).then_some(o.max_codes as usize),
    }
}

fn progress_hooks<'a>(o: &attt2m_generate_options) -> Hooks<'a> {
    let (progress, user_data) = (o.progress, o.user_data as usize);
    Hooks::progress(move |p| match progress {
        Some(f) => f(p.step as u32, p.max_steps as u32, user_data as *mut c_void) == 0,
        None => true,
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_compose(
    engine: *mut attt2m_engine,
    segments: *const attt2m_segment,
    segment_count: u32,
    opts: *const attt2m_generate_options,
    compose: *const attt2m_compose_options,
    out: *mut *mut attt2m_motion,
) -> c_int {
    guard(|| {
        if out.is_null() {
            return Err(invalid("attt2m_compose: out is NULL"));
        }
        *out = std::ptr::null_mut();
        let e = engine.as_ref().ok_or_else(|| invalid("engine is NULL"))?;
        if segments.is_null() || segment_count == 0 {
            return Err(invalid("attt2m_compose: no segments (segments is NULL or segment_count is 0)"));
        }
        let mut script = Vec::with_capacity(segment_count as usize);
        for (k, s) in std::slice::from_raw_parts(segments, segment_count as usize).iter().enumerate() {
            let t = text(s.text, &format!("segments[{k}].text"), false)?.unwrap_or_default();
            // seconds <= 0: END decides; NaN or infinite is refused as an option.
            let length = (s.seconds > 0.0 || !s.seconds.is_finite()).then_some(Length::Seconds(s.seconds));
            script.push(Segment::new(t, length));
        }
        let mut d = std::mem::MaybeUninit::uninit();
        let o = generate_options(opts, &mut d)?;
        let mut dc = std::mem::MaybeUninit::<attt2m_compose_options>::uninit();
        attt2m_compose_options_default(dc.as_mut_ptr());
        let c = match compose.as_ref() {
            Some(c) if (c.struct_size as usize) < size_of::<attt2m_compose_options>() => {
                return Err(invalid("attt2m_compose_options.struct_size is too small: fill it with attt2m_compose_options_default"))
            }
            Some(c) => c,
            None => &*dc.as_ptr(),
        };
        let prefix = match (c.prefix_code_count, c.clip_frames) {
            (0, 0) => Prefix::None,
            (n, 0) if !c.prefix_codes.is_null() => Prefix::Codes(std::slice::from_raw_parts(c.prefix_codes, n as usize).to_vec()),
            (0, f) if !c.clip_features.is_null() && c.clip_channels > 0 => {
                // Bounded before the copy: the model's channels, and half the free memory.
                let channels = lock(e).stats().0.numel();
                if c.clip_channels as usize != channels {
                    return Err(Failure(ATTT2M_ERR_INVALID_INPUT, format!("attt2m_compose_options.clip_channels is {}, but the model's features have {channels} channels", c.clip_channels)));
                }
                let len = f as usize * channels;
                let half_free = crate::gpu::host_available().map_or(u64::MAX, |b| b / 2);
                if len as u64 * 4 > half_free {
                    return Err(Failure(ATTT2M_ERR_INVALID_INPUT, format!("attt2m_compose_options.clip_frames {f} × {channels} channels is {} bytes, more than half the free memory ({half_free} bytes)", len as u64 * 4)));
                }
                let data = std::slice::from_raw_parts(c.clip_features, len).to_vec();
                Prefix::Clip(crate::Tensor::new(vec![f as usize, c.clip_channels as usize], data)?)
            }
            (n, f) if n > 0 && f > 0 => return Err(invalid("attt2m_compose_options: give prefix_codes or clip_features, not both")),
            _ => return Err(invalid("attt2m_compose_options: a count without its array (prefix_codes or clip_features is NULL, or clip_channels is 0)")),
        };
        let opts = ComposeOptions { sampling: sampling(o), samples: 1, keep: c.keep as usize, prefix, ..ComposeOptions::default() };
        let mut hooks = progress_hooks(o);
        let mut engine = lock(e);
        let comp = engine.compose_with(&script, &opts, &mut hooks)?;
        let m = comp.motions.into_iter().next().ok_or_else(|| Failure(ATTT2M_ERR_INTERNAL, "no motion composed".into()))?;
        let mut h = motion_handle(&m.motion, m.codes)?;
        h.segment_frames = m.segments.iter().map(|s| s.frames.start as u32).chain([h.frames]).collect();
        *out = Box::into_raw(Box::new(h));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_generate(engine: *mut attt2m_engine, text_utf8: *const c_char, opts: *const attt2m_generate_options, out: *mut *mut attt2m_motion) -> c_int {
    guard(|| {
        if out.is_null() {
            return Err(invalid("attt2m_generate: out is NULL"));
        }
        *out = std::ptr::null_mut();
        let e = engine.as_ref().ok_or_else(|| invalid("engine is NULL"))?;
        let prompt = text(text_utf8, "text", false)?.unwrap_or_default();
        let mut d = std::mem::MaybeUninit::uninit();
        let o = generate_options(opts, &mut d)?;
        let mut hooks = progress_hooks(o);
        let mut engine = lock(e);
        let gen = engine.generate_with(&[prompt], &GenerateOptions { sampling: sampling(o), samples: 1, batch_size: Some(1), per_prompt: Vec::new() }, &mut hooks)?;
        let g = gen.motions.into_iter().next().ok_or_else(|| Failure(ATTT2M_ERR_INTERNAL, "no motion generated".into()))?;
        let mut h = motion_handle(&g.motion, g.codes)?;
        h.segment_frames = vec![0, h.frames];
        *out = Box::into_raw(Box::new(h));
        Ok(())
    })
}

/// The arrays of a motion handle: positions, and the pose on the dataset's fixed rig.
fn motion_handle(m: &crate::io::motion::Motion, codes: Vec<u32>) -> Result<attt2m_motion, Failure> {
    let pose = m.rig_motion()?;
    let rig = crate::io::motion::Rig::for_dataset(pose.dataset);
    Ok(attt2m_motion {
        frames: m.num_frames() as u32,
        joints: m.num_joints() as u32,
        fps: m.fps,
        positions: m.joints.data.clone(),
        rotations: pose.frames.iter().flat_map(|f| f.rotations.iter().flatten().copied()).collect(),
        root_positions: pose.frames.iter().flat_map(|f| f.root_position).collect(),
        root_yaws: pose.frames.iter().map(|f| f.root_yaw).collect(),
        rest_offsets: rig.offsets.iter().flatten().copied().collect(),
        parents: rig.parents.to_vec(),
        names: rig.joint_names.iter().map(|n| CString::new(*n).unwrap_or_default()).collect(),
        codes,
        segment_frames: Vec::new(),
    })
}

macro_rules! getter {
    ($name:ident, $ty:ty, $default:expr, |$m:ident| $body:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(motion: *const attt2m_motion) -> $ty {
            match motion.as_ref() {
                Some($m) => $body,
                None => $default,
            }
        }
    };
}

getter!(attt2m_motion_frames, u32, 0, |m| m.frames);
getter!(attt2m_motion_joints, u32, 0, |m| m.joints);
getter!(attt2m_motion_fps, f32, 0.0, |m| m.fps);
getter!(attt2m_motion_positions, *const f32, std::ptr::null(), |m| m.positions.as_ptr());
getter!(attt2m_motion_rotations, *const f32, std::ptr::null(), |m| m.rotations.as_ptr());
getter!(attt2m_motion_root_positions, *const f32, std::ptr::null(), |m| m.root_positions.as_ptr());
getter!(attt2m_motion_root_yaws, *const f32, std::ptr::null(), |m| m.root_yaws.as_ptr());
getter!(attt2m_motion_rest_offsets, *const f32, std::ptr::null(), |m| m.rest_offsets.as_ptr());
getter!(attt2m_motion_parents, *const i32, std::ptr::null(), |m| m.parents.as_ptr());
getter!(attt2m_motion_code_count, u32, 0, |m| m.codes.len() as u32);
getter!(attt2m_motion_codes, *const u32, std::ptr::null(), |m| m.codes.as_ptr());
getter!(attt2m_motion_segment_count, u32, 0, |m| m.segment_frames.len().saturating_sub(1) as u32);
getter!(attt2m_motion_segment_frames, *const u32, std::ptr::null(), |m| m.segment_frames.as_ptr());

#[no_mangle]
pub unsafe extern "C" fn attt2m_motion_joint_name(motion: *const attt2m_motion, j: u32) -> *const c_char {
    match motion.as_ref().and_then(|m| m.names.get(j as usize)) {
        Some(n) => n.as_ptr(),
        None => std::ptr::null(),
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_motion_free(motion: *mut attt2m_motion) {
    if !motion.is_null() {
        drop(Box::from_raw(motion));
    }
}
