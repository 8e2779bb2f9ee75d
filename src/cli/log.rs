//! The library's log records (it prints nothing itself) as lines on stderr: the message alone,
//! as the command line has always printed its warnings and timings.

struct Stderr;

impl log::Log for Stderr {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.level() <= log::Level::Info
    }
    fn log(&self, r: &log::Record<'_>) {
        if self.enabled(r.metadata()) && r.target().starts_with("attt2m") {
            note!("{}", r.args());
        }
    }
    fn flush(&self) {}
}

/// Installs the stderr logger (once; a second call changes nothing).
pub fn install() {
    static LOGGER: Stderr = Stderr;
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log::LevelFilter::Info);
    }
}
