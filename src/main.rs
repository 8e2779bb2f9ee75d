//! The `attt2m` command line.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = attt2m::cli::Cli::parse();
    match attt2m::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
