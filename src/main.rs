//! The `attt2m` command line.

use clap::Parser;
use std::io::Write as _;
use std::process::ExitCode;

/// The message of a panic raised by `print!`/`println!` when standard output fails (a closed
/// pipe, a full disk).
fn stdout_failure(payload: &(dyn std::any::Any + Send)) -> Option<&str> {
    let msg = payload.downcast_ref::<String>().map(String::as_str).or_else(|| payload.downcast_ref::<&str>().copied())?;
    msg.starts_with("failed printing to stdout").then_some(msg)
}

/// Mesa's drivers print "XDG_RUNTIME_DIR is invalid or not set" where it is unset, which reads
/// as a failure: give them a private one (per user, mode 0700) before any device is opened.
fn ensure_runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|p| std::path::Path::new(&p).is_dir()) {
        return;
    }
    let user = std::env::var("USER").unwrap_or_else(|_| "user".into());
    let dir = std::env::temp_dir().join(format!("attt2m-runtime-{user}"));
    let mut b = std::fs::DirBuilder::new();
    b.recursive(true);
    #[cfg(unix)]
    std::os::unix::fs::DirBuilderExt::mode(&mut b, 0o700);
    if b.create(&dir).is_ok() {
        // Single-threaded here: nothing else reads the environment yet.
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

fn main() -> ExitCode {
    ensure_runtime_dir();
    // A failed write to stdout is not a bug: no panic message for it (others keep theirs).
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if stdout_failure(info.payload()).is_none() {
            default_hook(info);
        }
    }));
    // SIGINT, SIGTERM and the like: remove unfinished outputs (all or nothing), exit as a shell
    // expects.
    attt2m::cli::signals::install();
    // What the library reports (warnings, timings asked for) goes to stderr.
    attt2m::cli::log::install();
    let cli = attt2m::cli::Cli::parse();
    match std::panic::catch_unwind(|| attt2m::cli::run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            // A stderr that cannot be written loses the message, not the exit status.
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            ExitCode::FAILURE
        }
        // The reader went away (`attt2m tokenize … | head -1`): end quietly, as a shell pipe expects.
        Err(p) if stdout_failure(&*p).is_some_and(|m| m.contains("Broken pipe")) => ExitCode::SUCCESS,
        Err(p) => match stdout_failure(&*p) {
            Some(m) => {
                let _ = writeln!(std::io::stderr(), "error: writing to standard output: {}", m.trim_start_matches("failed printing to stdout: "));
                ExitCode::FAILURE
            }
            None => std::panic::resume_unwind(p),
        },
    }
}
