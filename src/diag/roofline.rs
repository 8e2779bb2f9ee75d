//! The device's roofline for `attt2m bench`: its copy bandwidth (the copy kernel over 32 MiB,
//! `cases::copy_probe`) and its FMA rate (`shaders/fma_peak.wgsl`), measured once per run, and
//! where each kernel's run stands against them: the time its bytes need at the copy bandwidth or
//! its FLOPs at the FMA rate, whichever is longer, over the time it took.

use crate::ops::uniforms::Uniform as _;
use crate::error::{Error, Result};
use crate::gpu::{Gpu, Kernel};
use std::sync::Arc;

/// The two roofs.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Peaks {
    /// GB/s of the copy kernel.
    pub copy_gbps: f64,
    /// GFLOP/s of the FMA kernel.
    pub fma_gflops: f64,
}

/// Which roof bounds a run, and the fraction of it the run reached (1 = on the roof).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Roof {
    /// `memory` or `compute`.
    pub bound: &'static str,
    pub fraction: f64,
}

/// Where a run of `flops` and `bytes` that took `secs` stands.
pub fn place(peaks: &Peaks, flops: f64, bytes: f64, secs: f64) -> Option<Roof> {
    let (mem, fma) = (bytes / (peaks.copy_gbps * 1e9), flops / (peaks.fma_gflops * 1e9));
    // Positive and finite, or nothing to place (NaN fails every comparison).
    let usable = |v: f64| v > 0.0 && v.is_finite();
    if !usable(secs) || !usable(mem.max(fma)) || !mem.is_finite() || !fma.is_finite() {
        return None;
    }
    Some(if mem >= fma { Roof { bound: "memory", fraction: mem / secs } } else { Roof { bound: "compute", fraction: fma / secs } })
}

/// Invocations of the FMA kernel per measurement (enough workgroups for every core) and its
/// iterations.
const FMA_INVOCATIONS: usize = 1 << 15;
const FMA_ITERS: usize = 2048;

/// Runs the FMA kernel over `x` (vec4s) with `iters` iterations `reps` times in one submission;
/// its output and the seconds from submit to done.
pub fn run_fma(gpu: &Gpu, x: &[f32], iters: usize, reps: usize) -> Result<(Vec<f32>, f64)> {
    if !x.len().is_multiple_of(4) || x.is_empty() {
        return Err(Error::invalid(format!("the FMA kernel takes whole vec4s, got {} floats", x.len())));
    }
    let n = x.len() / 4;
    let (n32, iters32) = (u32::try_from(n).map_err(|_| Error::invalid("too many vec4s"))?, u32::try_from(iters).map_err(|_| Error::invalid("too many iterations"))?);
    let pipeline = gpu.pipeline(&Kernel { shader: "fma_peak", entry: "main", defines: &[] })?;
    let input = gpu.upload_bytes("fma input", bytemuck::cast_slice(x))?;
    let bytes = (x.len() * 4) as u64;
    let out = gpu.allocate("fma output", bytes, || {
        gpu.device.create_buffer(&wgpu::BufferDescriptor { label: Some("fma output"), size: bytes, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false })
    })?;
    let staging = gpu.allocate("fma readback", bytes, || {
        gpu.device.create_buffer(&wgpu::BufferDescriptor { label: Some("fma readback"), size: bytes, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false })
    })?;
    let uniform = gpu.device.create_buffer(&wgpu::BufferDescriptor { label: Some("fma params"), size: 16, usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
    // The uniform block, padded to the 16 bytes a uniform binding takes at least.
    let mut words = [0u32; 4];
    words[..2].copy_from_slice(crate::ops::uniforms::FmaParams { n: n32, iters: iters32 }.words());
    gpu.queue.write_buffer(&uniform, 0, bytemuck::cast_slice(&words));
    let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("fma"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: input.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: out.as_entire_binding() },
        ],
    });
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        let groups = crate::gpu::groups_for(n);
        for _ in 0..reps.max(1) {
            pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
        }
    }
    enc.copy_buffer_to_buffer(&out, 0, &staging, 0, bytes);
    let t = std::time::Instant::now();
    gpu.queue.submit([enc.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(Error::Gpu(format!("the FMA kernel was rejected: {e}")));
    }
    staging.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    gpu.wait()?;
    let secs = t.elapsed().as_secs_f64();
    let data = staging.slice(..).get_mapped_range().map_err(|e| Error::Gpu(format!("reading the FMA kernel's output: {e}")))?;
    Ok((bytemuck::cast_slice(&data).to_vec(), secs))
}

/// GFLOP/s of the FMA kernel: the difference of a 1- and a `reps`-dispatch submission, so
/// submit and readback cancel.
pub fn fma_gflops(gpu: &Arc<Gpu>, reps: usize) -> Result<f64> {
    let x: Vec<f32> = (0..FMA_INVOCATIONS * 4).map(|i| (i % 97) as f32 / 97.0).collect();
    run_fma(gpu, &x, FMA_ITERS, 1)?; // compiled, warmed
    let (_, one) = run_fma(gpu, &x, FMA_ITERS, 1)?;
    let reps = reps.max(2);
    let (_, many) = run_fma(gpu, &x, FMA_ITERS, reps)?;
    let per = ((many - one) / (reps - 1) as f64).max(many / reps as f64 * 0.05);
    Ok((FMA_INVOCATIONS * FMA_ITERS * 64) as f64 / per / 1e9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_is_placed_under_the_roof_that_bounds_it() {
        let peaks = Peaks { copy_gbps: 10.0, fma_gflops: 100.0 };
        // 1 GB at 10 GB/s is 0.1 s; 1 GFLOP at 100 GFLOP/s is 0.01 s: memory bounds it.
        assert_eq!(place(&peaks, 1e9, 1e9, 0.2), Some(Roof { bound: "memory", fraction: 0.5 }));
        // 100 GFLOP is 1 s of FMA, 1 MB is nothing: compute.
        assert_eq!(place(&peaks, 1e11, 1e6, 4.0), Some(Roof { bound: "compute", fraction: 0.25 }));
        assert_eq!(place(&peaks, 0.0, 0.0, 1.0), None);
        assert_eq!(place(&peaks, 1e9, 1e9, 0.0), None);
        assert_eq!(place(&Peaks { copy_gbps: 0.0, fma_gflops: 100.0 }, 1e9, 1e9, 1.0), None);
    }
}
