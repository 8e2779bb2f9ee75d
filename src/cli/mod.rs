//! Subcommands of the `attt2m` binary (wired into `src/main.rs`).

pub mod sample;
