//! The option structs of the header, their defaults, and reading a caller's struct by its
//! `struct_size`: the bytes it declares over the defaults (fields appended since its header
//! keep their defaults), refused below the first version's size.

use crate::{invalid, text, Failure};
use attt2m_rs::engine::{Dtype, EngineOptions, Phase, PromptOptions};
use attt2m_rs::gpu::RuntimeOptions;
use attt2m_rs::model::sampler::SampleOptions;
use std::ffi::{c_char, c_int, c_void};
use std::mem::offset_of;

#[repr(C)]
#[derive(Clone, Copy)]
pub struct attt2m_open_options {
    pub struct_size: u32,
    pub adapter: *const c_char,
    pub f16: c_int,
    pub tokenizer: *const c_char,
    // since 0.2
    pub dtype: *const c_char,
    pub use_environment: c_int,
    pub on_progress: Option<OnProgressFn>,
    pub user_data: *mut c_void,
}

pub type ProgressFn = extern "C" fn(step: u32, total: u32, user_data: *mut c_void) -> c_int;
pub type OnProgressFn = extern "C" fn(progress: *const attt2m_progress, user_data: *mut c_void) -> c_int;

#[repr(C)]
#[derive(Clone, Copy)]
pub struct attt2m_generate_options {
    pub struct_size: u32,
    pub seed: u64,
    pub min_codes: u32,
    pub max_codes: u32,
    pub temperature: f32,
    pub top_k: u32,
    pub greedy: c_int,
    pub progress: Option<ProgressFn>,
    pub user_data: *mut c_void,
    // since 0.2
    pub on_progress: Option<OnProgressFn>,
}

#[repr(C)]
#[derive(Clone, Copy)]
pub struct attt2m_progress {
    pub struct_size: u32,
    pub phase: c_int,
    pub step: u32,
    pub steps: u32,
    pub segment: u32,
    pub segment_count: u32,
    pub first_row: u32,
    pub rows: u32,
}

pub const ATTT2M_PHASE_TOKENIZE: c_int = 0;
pub const ATTT2M_PHASE_TEXT: c_int = 1;
pub const ATTT2M_PHASE_SAMPLING: c_int = 2;
pub const ATTT2M_PHASE_DECODE: c_int = 3;
pub const ATTT2M_PHASE_LOAD: c_int = 4;

pub(crate) fn phase_code(p: Phase) -> c_int {
    match p {
        Phase::Tokenize => ATTT2M_PHASE_TOKENIZE,
        Phase::Text => ATTT2M_PHASE_TEXT,
        Phase::Sampling => ATTT2M_PHASE_SAMPLING,
        Phase::Decode => ATTT2M_PHASE_DECODE,
        Phase::Load => ATTT2M_PHASE_LOAD,
    }
}

#[repr(C)]
#[derive(Clone, Copy)]
pub struct attt2m_segment {
    pub struct_size: u32,
    pub text: *const c_char,
    pub seconds: f32,
}

#[repr(C)]
#[derive(Clone, Copy)]
pub struct attt2m_compose_options {
    pub struct_size: u32,
    pub keep: u32,
    pub prefix_codes: *const u32,
    pub prefix_code_count: u32,
    pub clip_features: *const f32,
    pub clip_frames: u32,
    pub clip_channels: u32,
    // since 0.2
    pub new_frames_only: c_int,
}

#[repr(C)]
#[derive(Clone, Copy)]
pub struct attt2m_model_info {
    pub struct_size: u32,
    pub dataset: *const c_char,
    pub fps: f32,
    pub joints: u32,
    pub frames_per_code: u32,
    pub max_codes: u32,
    pub units_per_meter: f32,
    pub dtype: *const c_char,
}

/// The size of each struct in the first version of the ABI (0.1's layout where it had one):
/// the least `struct_size` accepted.
pub const OPEN_OPTIONS_V1: usize = offset_of!(attt2m_open_options, dtype);
pub const GENERATE_OPTIONS_V1: usize = offset_of!(attt2m_generate_options, on_progress);
pub const COMPOSE_OPTIONS_V1: usize = offset_of!(attt2m_compose_options, new_frames_only);
pub const SEGMENT_V1: usize = size_of::<attt2m_segment>();
pub const MODEL_INFO_V1: usize = size_of::<attt2m_model_info>();

/// `*p` as a caller of any version filled it: its `struct_size` bytes over `defaults`, the size
/// field then ours; NULL: the defaults. `what` names the struct in errors.
pub(crate) unsafe fn versioned<T: Copy>(p: *const T, first: usize, defaults: T, what: &str) -> Result<T, Failure> {
    if p.is_null() {
        return Ok(defaults);
    }
    let size = (p as *const u32).read_unaligned() as usize;
    if size < first {
        return Err(invalid(format!("{what}.struct_size is {size}, below the first version's {first} bytes: fill it with {what}_default (or sizeof)")));
    }
    let mut out = defaults;
    std::ptr::copy_nonoverlapping(p as *const u8, &mut out as *mut T as *mut u8, size.min(size_of::<T>()));
    (&mut out as *mut T as *mut u32).write(size_of::<T>() as u32);
    Ok(out)
}

pub(crate) fn open_defaults() -> attt2m_open_options {
    attt2m_open_options { struct_size: size_of::<attt2m_open_options>() as u32, adapter: std::ptr::null(), f16: 0, tokenizer: std::ptr::null(), dtype: std::ptr::null(), use_environment: 0, on_progress: None, user_data: std::ptr::null_mut() }
}

pub(crate) fn generate_defaults() -> attt2m_generate_options {
    let d = SampleOptions::default();
    attt2m_generate_options {
        struct_size: size_of::<attt2m_generate_options>() as u32,
        seed: d.seed,
        min_codes: d.min_tokens as u32,
        max_codes: 0,
        temperature: d.temperature,
        top_k: d.top_k as u32,
        greedy: 0,
        progress: None,
        user_data: std::ptr::null_mut(),
        on_progress: None,
    }
}

pub(crate) fn compose_defaults() -> attt2m_compose_options {
    attt2m_compose_options {
        struct_size: size_of::<attt2m_compose_options>() as u32,
        keep: attt2m_rs::engine::DEFAULT_KEEP as u32,
        prefix_codes: std::ptr::null(),
        prefix_code_count: 0,
        clip_features: std::ptr::null(),
        clip_frames: 0,
        clip_channels: 0,
        new_frames_only: 0,
    }
}

/// Writes the first `size` bytes of `full` (at most all of it) to `p` and sets its
/// `struct_size` to what was written: a caller's struct of any version gets the defaults of the
/// fields it has, and nothing past its end is touched.
unsafe fn init_into<T: Copy>(p: *mut T, size: usize, full: T) {
    if p.is_null() || size < size_of::<u32>() {
        return;
    }
    let n = size.min(size_of::<T>());
    std::ptr::copy_nonoverlapping(&full as *const T as *const u8, p as *mut u8, n);
    (p as *mut u32).write_unaligned(n as u32);
}

/// The `_init` functions take the caller's `sizeof` (the header's `_default` macros pass it);
/// the `_default` symbols, which programs built against 0.1 call, fill the first version's
/// fields only (all such a program's struct has).
#[no_mangle]
pub unsafe extern "C" fn attt2m_open_options_init(opts: *mut attt2m_open_options, size: usize) {
    init_into(opts, size, open_defaults());
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_open_options_default(opts: *mut attt2m_open_options) {
    init_into(opts, OPEN_OPTIONS_V1, open_defaults());
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_generate_options_init(opts: *mut attt2m_generate_options, size: usize) {
    init_into(opts, size, generate_defaults());
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_generate_options_default(opts: *mut attt2m_generate_options) {
    init_into(opts, GENERATE_OPTIONS_V1, generate_defaults());
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_compose_options_init(opts: *mut attt2m_compose_options, size: usize) {
    init_into(opts, size, compose_defaults());
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_compose_options_default(opts: *mut attt2m_compose_options) {
    init_into(opts, COMPOSE_OPTIONS_V1, compose_defaults());
}

/// The generate options at `opts` (NULL: the defaults).
pub(crate) unsafe fn generate_options(opts: *const attt2m_generate_options) -> Result<attt2m_generate_options, Failure> {
    versioned(opts, GENERATE_OPTIONS_V1, generate_defaults(), "attt2m_generate_options")
}

/// The compose options at `opts` (NULL: the defaults).
pub(crate) unsafe fn compose_options(opts: *const attt2m_compose_options) -> Result<attt2m_compose_options, Failure> {
    versioned(opts, COMPOSE_OPTIONS_V1, compose_defaults(), "attt2m_compose_options")
}

/// The open options at `opts` (NULL: the defaults).
pub(crate) unsafe fn open_options(opts: *const attt2m_open_options) -> Result<attt2m_open_options, Failure> {
    versioned(opts, OPEN_OPTIONS_V1, open_defaults(), "attt2m_open_options")
}

/// The library's options to open a model with (the environment only where asked).
pub(crate) unsafe fn engine_options(o: &attt2m_open_options) -> Result<EngineOptions, Failure> {
    let dtype = match text(o.dtype, "attt2m_open_options.dtype", true)? {
        None if o.f16 != 0 => Dtype::F16,
        None => Dtype::FromBundle,
        Some("f16") => Dtype::F16,
        Some("f32") if o.f16 == 0 => Dtype::F32,
        Some("f32") => return Err(invalid("attt2m_open_options: dtype \"f32\" contradicts f16 = 1")),
        Some(other) => return Err(invalid(format!("attt2m_open_options.dtype is \"{other}\": expected \"f16\", \"f32\" or NULL (as the bundle stores them)"))),
    };
    let runtime = if o.use_environment != 0 { RuntimeOptions::from_env()? } else { RuntimeOptions::default() };
    Ok(EngineOptions {
        adapter: text(o.adapter, "attt2m_open_options.adapter", true)?.map(String::from),
        dtype,
        tokenizer: text(o.tokenizer, "attt2m_open_options.tokenizer", true)?.map(Into::into),
        runtime: Some(runtime),
    })
}

/// The draws of `o`.
pub(crate) fn sampling(o: &attt2m_generate_options) -> SampleOptions {
    SampleOptions {
        greedy: o.greedy != 0,
        seed: o.seed,
        temperature: o.temperature,
        top_k: o.top_k as usize,
        min_tokens: o.min_codes as usize,
        max_tokens: (o.max_codes > 0).then_some(o.max_codes as usize),
    }
}

/// `o` as one prompt's options of a batch (every field its own).
pub(crate) fn prompt_options(o: &attt2m_generate_options) -> PromptOptions {
    let s = sampling(o);
    PromptOptions {
        seed: Some(s.seed),
        greedy: Some(s.greedy),
        temperature: Some(s.temperature),
        top_k: Some(s.top_k),
        length: None,
        min_tokens: Some(s.min_tokens),
        max_tokens: s.max_tokens,
    }
}
