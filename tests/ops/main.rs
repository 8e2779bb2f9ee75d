//! Every operator's WGSL kernel against its scalar CPU reference, over random shapes: 1, primes,
//! non-multiples of every tile, and the model's real sizes. Tolerance per op:
//! `|gpu - ref| <= atol + rtol * |ref|`. And every launcher refuses out-of-range specs (`bindings`).

mod harness;

mod attention;
mod bindings;
mod codebook;
mod conv1d;
mod elementwise;
mod fuse;
mod gru;
mod layernorm;
mod leaky_relu;
mod linear;
mod misc;
mod nonfinite;
mod pass_cache;
mod sample;
