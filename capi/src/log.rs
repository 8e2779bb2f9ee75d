//! `attt2m_set_log_callback`: the library's `log` records (it prints nothing itself) handed to
//! the application's callback.

use std::ffi::{c_char, c_int, c_void, CString};
use std::sync::RwLock;

pub const ATTT2M_LOG_ERROR: c_int = 1;
pub const ATTT2M_LOG_WARN: c_int = 2;
pub const ATTT2M_LOG_INFO: c_int = 3;
pub const ATTT2M_LOG_DEBUG: c_int = 4;

type Callback = extern "C" fn(level: c_int, message: *const c_char, user_data: *mut c_void);

/// The callback and its user data (as an address: the caller vouches for its threads).
static SINK: RwLock<Option<(Callback, usize)>> = RwLock::new(None);

struct ToCallback;

impl log::Log for ToCallback {
    fn enabled(&self, _: &log::Metadata<'_>) -> bool {
        SINK.read().is_ok_and(|s| s.is_some())
    }
    fn log(&self, r: &log::Record<'_>) {
        let Ok(sink) = SINK.read() else { return };
        if let Some((f, user)) = *sink {
            let level = match r.level() {
                log::Level::Error => ATTT2M_LOG_ERROR,
                log::Level::Warn => ATTT2M_LOG_WARN,
                log::Level::Info => ATTT2M_LOG_INFO,
                log::Level::Debug | log::Level::Trace => ATTT2M_LOG_DEBUG,
            };
            let msg = CString::new(r.args().to_string().replace('\0', " ")).unwrap_or_default();
            // A panic must not unwind into C through the caller's logging.
            let _ = std::panic::catch_unwind(|| f(level, msg.as_ptr(), user as *mut c_void));
        }
    }
    fn flush(&self) {}
}

#[no_mangle]
pub extern "C" fn attt2m_set_log_callback(callback: Option<Callback>, user_data: *mut c_void) {
    static LOGGER: ToCallback = ToCallback;
    if let Ok(mut s) = SINK.write() {
        *s = callback.map(|f| (f, user_data as usize));
    }
    // The first call installs the forwarding logger (a process has one `log` logger; in this
    // library's copy of `log` it is ours).
    let _ = log::set_logger(&LOGGER);
    log::set_max_level(if callback.is_some() { log::LevelFilter::Debug } else { log::LevelFilter::Off });
}
