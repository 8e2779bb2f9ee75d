//! Command-line subcommands, one module each; `src/main.rs` wires them into the binary.

pub mod joints;
