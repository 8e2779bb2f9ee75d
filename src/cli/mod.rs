//! Command-line subcommands (each a self-contained `Args` struct plus `run`).

pub mod convert;
pub mod inspect;
pub mod synth;
