//! Signals that end a run: outputs all or nothing, never a temporary left behind.
//!
//! SIGINT, SIGTERM and SIGHUP go through `ctrlc` (exit 130). The other signals whose default is
//! to terminate without a core (SIGUSR1, SIGUSR2, SIGALRM, SIGVTALRM, SIGPROF) are forwarded the
//! same way, through a pipe to a thread (a handler may only write), and exit 128 + the signal's
//! number as a shell reports it. SIGXFSZ (a file-size limit) is ignored, so the write that
//! passes the limit fails with "File too large" and the run discards its temporaries.

use crate::io::output::{stop_removing_temporaries, Stopped};

/// Removes unfinished outputs and exits with `code` (0 where every output was in place).
fn exit_removing_temporaries(code: i32) -> ! {
    stop_removing_temporaries(code, |stopped, code| match stopped {
        Stopped::AllCommitted => {
            note!("interrupted after every output was written");
            std::process::exit(0)
        }
        Stopped::Removed(0) => {
            note!("interrupted");
            std::process::exit(code)
        }
        Stopped::Removed(n) => {
            note!("interrupted: removed {n} unfinished output file(s)");
            std::process::exit(code)
        }
    })
}

/// Installs the handlers; call once, before any work.
pub fn install() {
    let _ = ctrlc::set_handler(|| exit_removing_temporaries(130));
    #[cfg(unix)]
    forward_others();
}

#[cfg(unix)]
static PIPE_WRITE: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(-1);

#[cfg(unix)]
extern "C" fn on_signal(sig: libc::c_int) {
    let b = sig as u8;
    // SAFETY: write(2) is async-signal-safe; the byte outlives the call.
    unsafe { libc::write(PIPE_WRITE.load(std::sync::atomic::Ordering::Relaxed), (&b as *const u8).cast(), 1) };
}

#[cfg(unix)]
fn forward_others() {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: pipe2 writes two descriptors into the array; signal() installs a handler that only
    // calls write(2) on the pipe; SIG_IGN for SIGXFSZ.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
        if libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) != 0 {
            return;
        }
        PIPE_WRITE.store(fds[1], std::sync::atomic::Ordering::Relaxed);
    }
    let read = fds[0];
    let spawned = std::thread::Builder::new().name("signals".into()).spawn(move || loop {
        let mut b = 0u8;
        // SAFETY: reads one byte into `b`.
        let n = unsafe { libc::read(read, (&mut b as *mut u8).cast(), 1) };
        if n == 1 {
            exit_removing_temporaries(128 + i32::from(b));
        }
        if n == 0 {
            return;
        }
    });
    if spawned.is_err() {
        return;
    }
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    for sig in [libc::SIGUSR1, libc::SIGUSR2, libc::SIGALRM, libc::SIGVTALRM, libc::SIGPROF] {
        // SAFETY: the handler is async-signal-safe (see `on_signal`).
        unsafe { libc::signal(sig, handler) };
    }
}
