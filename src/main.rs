//! The `attt2m` command line.

use clap::Parser;
use std::process::ExitCode;

/// The message of a panic raised by `print!`/`println!` when standard output fails (a closed
/// pipe, a full disk).
fn stdout_failure(payload: &(dyn std::any::Any + Send)) -> Option<&str> {
    let msg = payload.downcast_ref::<String>().map(String::as_str).or_else(|| payload.downcast_ref::<&str>().copied())?;
    msg.starts_with("failed printing to stdout").then_some(msg)
}

fn main() -> ExitCode {
    // A failed write to stdout is not a bug: no panic message for it (others keep theirs).
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if stdout_failure(info.payload()).is_none() {
            default_hook(info);
        }
    }));
    let cli = attt2m::cli::Cli::parse();
    match std::panic::catch_unwind(|| attt2m::cli::run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
        // The reader went away (`attt2m tokenize … | head -1`): end quietly, as a shell pipe expects.
        Err(p) if stdout_failure(&*p).is_some_and(|m| m.contains("Broken pipe")) => ExitCode::SUCCESS,
        Err(p) => match stdout_failure(&*p) {
            Some(m) => {
                eprintln!("error: writing to standard output: {}", m.trim_start_matches("failed printing to stdout: "));
                ExitCode::FAILURE
            }
            None => std::panic::resume_unwind(p),
        },
    }
}
