//! Command-line subcommands; `src/main.rs` wires them into clap.

pub mod clip;
