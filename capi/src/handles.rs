//! Models, contexts and the engine shorthand. A model is the weights on one device, shared by
//! reference count (a context keeps its model alive); a context is one generation at a time,
//! and a call on a context already in one returns `ATTT2M_ERR_BUSY` instead of waiting (a
//! callback calling back into its own context would otherwise deadlock).

use crate::options::{attt2m_model_info, engine_options, open_options, MODEL_INFO_V1};
use crate::{guard, invalid, text, Failure, ATTT2M_ERR_BUSY};
use attt2m_rs::backend::GpuBackend;
use attt2m_rs::engine::{Engine, Model};
use attt2m_rs::gpu::WeightDType;
use std::ffi::{c_char, c_int, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};

/// `attt2m_model`: a loaded model and the strings its info points at.
pub struct attt2m_model {
    pub(crate) model: Arc<Model<GpuBackend>>,
    dataset: CString,
    dtype: CString,
}

/// `attt2m_context`: one generation at a time on a model.
pub struct attt2m_context {
    engine: Mutex<Engine<GpuBackend>>,
}

/// `attt2m_engine`: a model and one context on it.
pub struct attt2m_engine {
    model: attt2m_model,
    pub(crate) context: attt2m_context,
}

impl attt2m_model {
    fn new(model: Arc<Model<GpuBackend>>) -> Self {
        let info = model.info();
        let dtype = match info.dtype {
            WeightDType::F16 => "f16",
            WeightDType::F32 => "f32",
        };
        attt2m_model { dataset: CString::new(info.dataset.name()).unwrap_or_default(), dtype: CString::new(dtype).unwrap_or_default(), model }
    }
}

impl attt2m_context {
    pub(crate) fn new(model: &attt2m_model) -> Self {
        attt2m_context { engine: Mutex::new(model.model.context()) }
    }

    /// The context's engine for one call, or `ATTT2M_ERR_BUSY` when a call holds it.
    pub(crate) fn enter(&self) -> Result<MutexGuard<'_, Engine<GpuBackend>>, Failure> {
        match self.engine.try_lock() {
            Ok(e) => Ok(e),
            // A panic inside a call was caught and reported; the engine itself is still whole.
            Err(TryLockError::Poisoned(p)) => Ok(p.into_inner()),
            Err(TryLockError::WouldBlock) => Err(Failure(ATTT2M_ERR_BUSY, "the context is in a call already (re-entered from a callback, or used from two threads): give each thread its own context (attt2m_context_new)".into())),
        }
    }
}

unsafe fn open(bundle_path: *const c_char, opts: *const crate::attt2m_open_options) -> Result<attt2m_model, Failure> {
    let path = text(bundle_path, "bundle_path", false)?.unwrap_or_default();
    let o = open_options(opts)?;
    let options = engine_options(&o)?;
    let mut hooks = crate::generate::hooks_of(o.on_progress.map(|f| (None, Some(f), o.user_data as usize)).into_iter().collect());
    Ok(attt2m_model::new(Model::open_with(path.as_ref(), &options, &mut hooks)?))
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_model_open(bundle_path: *const c_char, opts: *const crate::attt2m_open_options, out: *mut *mut attt2m_model) -> c_int {
    guard(|| {
        let out = out.as_mut().ok_or_else(|| invalid("attt2m_model_open: out is NULL"))?;
        *out = std::ptr::null_mut();
        *out = Box::into_raw(Box::new(open(bundle_path, opts)?));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_model_free(model: *mut attt2m_model) {
    if !model.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(model))));
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_model_get_info(model: *const attt2m_model, info: *mut attt2m_model_info) -> c_int {
    guard(|| {
        let m = model.as_ref().ok_or_else(|| invalid("model is NULL"))?;
        if info.is_null() {
            return Err(invalid("attt2m_model_get_info: info is NULL"));
        }
        let size = (info as *const u32).read_unaligned() as usize;
        if size < MODEL_INFO_V1 {
            return Err(invalid(format!("attt2m_model_info.struct_size is {size}, below the first version's {MODEL_INFO_V1} bytes: set it to sizeof(attt2m_model_info)")));
        }
        let i = m.model.info();
        let full = attt2m_model_info {
            struct_size: size as u32,
            dataset: m.dataset.as_ptr(),
            fps: i.fps,
            joints: i.joints as u32,
            frames_per_code: i.frames_per_code as u32,
            max_codes: i.max_codes as u32,
            units_per_meter: i.units_per_meter,
            dtype: m.dtype.as_ptr(),
        };
        // As many bytes as the caller's struct has (a newer header's fields past ours untouched).
        std::ptr::copy_nonoverlapping(&full as *const attt2m_model_info as *const u8, info as *mut u8, size.min(size_of::<attt2m_model_info>()));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_context_new(model: *mut attt2m_model, out: *mut *mut attt2m_context) -> c_int {
    guard(|| {
        let out = out.as_mut().ok_or_else(|| invalid("attt2m_context_new: out is NULL"))?;
        *out = std::ptr::null_mut();
        let m = model.as_ref().ok_or_else(|| invalid("model is NULL"))?;
        *out = Box::into_raw(Box::new(attt2m_context::new(m)));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_context_free(ctx: *mut attt2m_context) {
    if !ctx.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(ctx))));
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_context_warm_up(ctx: *mut attt2m_context, rows: *const u32, n: usize) -> c_int {
    guard(|| {
        let c = ctx.as_ref().ok_or_else(|| invalid("ctx is NULL"))?;
        let sizes: Vec<usize> = match (rows.is_null(), n) {
            (_, 0) => vec![1],
            (true, _) => return Err(invalid("attt2m_context_warm_up: rows is NULL with n > 0")),
            (false, n) => std::slice::from_raw_parts(rows, n).iter().map(|&r| r as usize).collect(),
        };
        let cap = attt2m_rs::engine::DEFAULT_MAX_ROWS;
        if let Some(&r) = sizes.iter().find(|&&r| r == 0 || r > cap) {
            return Err(invalid(format!("attt2m_context_warm_up: a batch of {r} rows; give 1 to {cap}")));
        }
        c.enter()?.warm_up_rows(&sizes)?;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_engine_open(bundle_path: *const c_char, opts: *const crate::attt2m_open_options, out: *mut *mut attt2m_engine) -> c_int {
    guard(|| {
        let out = out.as_mut().ok_or_else(|| invalid("attt2m_engine_open: out is NULL"))?;
        *out = std::ptr::null_mut();
        let model = open(bundle_path, opts)?;
        let context = attt2m_context::new(&model);
        *out = Box::into_raw(Box::new(attt2m_engine { model, context }));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_engine_free(engine: *mut attt2m_engine) {
    if !engine.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(engine))));
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_engine_model(engine: *mut attt2m_engine) -> *mut attt2m_model {
    match engine.as_mut() {
        Some(e) => &mut e.model,
        None => std::ptr::null_mut(),
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_engine_warm_up(engine: *mut attt2m_engine) -> c_int {
    match engine.as_mut() {
        Some(e) => attt2m_context_warm_up(&mut e.context, std::ptr::null(), 0),
        None => guard(|| Err(invalid("engine is NULL"))),
    }
}
