//! `cargo bench --bench kernels`: every operator at the model's sizes on the local adapter
//! (GFLOP/s or GB/s, % of the copy kernel's bandwidth), next to the scalar reference: the same
//! measurements as `attt2m bench`, one row per kernel variant.

use attt2m::diag::{self, cases};
use attt2m::gpu::Gpu;
use std::sync::Arc;

fn main() -> attt2m::Result<()> {
    let gpu = Arc::new(Gpu::new(None)?);
    println!("adapter: {}", gpu.describe());
    let copy = diag::run_case(&cases::copy_probe(), &gpu, 10, false, diag::Variant::PORTABLE)?;
    println!("copy bandwidth (WGSL copy kernel, 32 MiB): {:.2} GB/s", copy.gbps.unwrap_or(0.0));
    let mut out = Vec::new();
    for c in &cases::full() {
        // The portable kernel and, where the adapter has fixed-width subgroups, the subgroup variant.
        for variant in diag::variants(c, &gpu) {
            out.push(diag::run_case(c, &gpu, 10, true, variant)?);
        }
    }
    print!("{}", diag::table(&out, copy.gbps));
    Ok(())
}
