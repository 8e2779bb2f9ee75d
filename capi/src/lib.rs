//! The C ABI declared in `include/attt2m.h` (`libattt2m.so`, `libattt2m.a`): models, contexts
//! and the engine shorthand (`handles`), options read by their `struct_size` (`options`),
//! generation, batches and composition (`generate`), motion data (`motion`). Status codes come
//! from [`attt2m_rs::ErrorKind`]; the last error is per thread. Every entry point catches panics
//! (none crosses into C) and checks its pointers.

#![allow(non_camel_case_types)] // C names, as the header spells them
#![allow(clippy::missing_safety_doc)] // the header documents each function's contract

mod generate;
mod handles;
mod log;
mod motion;
mod options;
#[cfg(test)]
mod tests;

pub use generate::*;
pub use handles::*;
pub use log::*;
pub use motion::*;
pub use options::*;

use attt2m_rs::{Error, ErrorKind};
use std::cell::RefCell;
use std::ffi::{c_char, c_int, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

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
pub const ATTT2M_ERR_BUSY: c_int = -15;

/// The ABI this library implements (the header's `ATTT2M_ABI_VERSION`, the SONAME's number).
pub const ABI_VERSION: u32 = 0;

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
        // A kind newer than this match: still a failure, said as the library says it.
        _ => ATTT2M_ERR_INTERNAL,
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
pub(crate) struct Failure(pub(crate) c_int, pub(crate) String);

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        match e {
            // A text the model cannot take (empty, whitespace, no tokens) is input, not an option.
            Error::BadOption { option: "text", msg } => Failure(ATTT2M_ERR_INVALID_INPUT, msg),
            Error::BadOption { option, msg } => Failure(ATTT2M_ERR_BAD_OPTION, c_option_message(option, &msg)),
            e => Failure(code(e.kind()), e.to_string()),
        }
    }
}

/// The library's option names as C spells them (its messages name the library's options).
const C_OPTIONS: [(&str, &str); 7] = [
    ("temperature", "attt2m_generate_options.temperature"),
    ("max_tokens", "attt2m_generate_options.max_codes"),
    ("min_tokens", "attt2m_generate_options.min_codes"),
    ("top_k", "attt2m_generate_options.top_k"),
    ("greedy", "attt2m_generate_options.greedy"),
    ("keep", "attt2m_compose_options.keep"),
    ("length", "attt2m_segment.seconds"),
];

/// `msg` about library option `option`, led by the C field it came from.
fn c_option_message(option: &str, msg: &str) -> String {
    match C_OPTIONS.iter().find(|(o, _)| *o == option) {
        Some((_, field)) if !msg.starts_with(field) => format!("{field}: {msg}"),
        _ => msg.to_string(),
    }
}

pub(crate) fn invalid(msg: impl Into<String>) -> Failure {
    Failure(ATTT2M_ERR_INVALID_ARGUMENT, msg.into())
}

/// Runs an entry point: clears the last error, maps failures and panics to status codes.
pub(crate) fn guard(f: impl FnOnce() -> Result<(), Failure>) -> c_int {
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
pub(crate) unsafe fn text<'a>(p: *const c_char, what: &str, optional: bool) -> Result<Option<&'a str>, Failure> {
    if p.is_null() {
        return if optional { Ok(None) } else { Err(invalid(format!("{what} is NULL"))) };
    }
    CStr::from_ptr(p).to_str().map(Some).map_err(|_| invalid(format!("{what} is not UTF-8")))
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
pub extern "C" fn attt2m_abi_version() -> u32 {
    ABI_VERSION
}
