//! Command-line front ends, one module per command family (wired into `main.rs` by the lead).

pub mod vq;
