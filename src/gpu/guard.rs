//! Guard-band runs (`RuntimeOptions::guard_band`, `ATTT2M_GUARD_BAND=1`; tests only): each
//! dispatch of a pass runs on its own, every buffer binding replaced by a copy of exactly the
//! bytes its launcher states (`gpu/bounds.rs`) inside a larger buffer whose remainder holds a
//! poison value (all bits set: NaN as f32 and as f16, the largest index as u32). A kernel that
//! reads past its stated range computes with poison (its output then differs from the
//! reference), and one that writes past it changes the poison, which is checked after each
//! dispatch and reported naming the dispatch and binding. What the kernel wrote within range is
//! copied back, so the pass computes what it would have.
//!
//! The same copies serve `ATTT2M_PROFILE=2`: after the pass has run, each dispatch is timed alone
//! on copies of its operands and nothing is copied back, so timing never changes a live buffer
//! (re-running a dispatch in place would apply a residual add or a cache write twice).

use super::bounds::Reach;
use super::graph::{Access, BufRef, Graph, PARAM_SLOT};
use super::pass::Prepared;
use super::Gpu;
use crate::error::{Error, Result};

/// Poison bytes past each binding's range.
const GUARD_BYTES: u64 = 256;
/// Bound sizes are rounded up to this (the widest element a kernel declares, `vec4<u64>`).
const BIND_ALIGN: u64 = 32;

/// One binding replaced by its guarded copy.
struct Guarded {
    binding: usize,
    copy: wgpu::Buffer,
    original: std::sync::Arc<wgpu::Buffer>,
    reach: u64,
    write: bool,
}

/// What a run on copies is for.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Mode {
    /// Copy what the kernel wrote back and check the poison (the pass's results come from it).
    Guard,
    /// Time each dispatch alone; copy nothing back (the pass has already run).
    Time,
}

/// Runs `g`'s dispatches on `p`'s buffers one by one, each on guarded copies of its bindings.
pub(super) fn run(g: &Graph, gpu: &Gpu, p: &Prepared, mode: Mode) -> Result<()> {
    let used = g.input_textures_used();
    let input_textures: Vec<_> = (0..used).map(|i| gpu.input_texture(i, g.input_texture_bytes)).collect::<Result<_>>()?;
    for (i, d) in g.dispatches.iter().enumerate() {
        let mut guarded = Vec::new();
        let mut views = Vec::new();
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("guard band") });
        for (j, (b, access)) in d.bindings.iter().enumerate() {
            let (buf, size) = match b {
                BufRef::Temp(t) => (p.slots[p.slot_of[*t]].clone(), g.temps[*t].bytes),
                BufRef::Fixed(buf) => (buf.clone(), buf.size()),
                BufRef::Texture(view, _) => {
                    views.push((j, view.clone()));
                    continue;
                }
                BufRef::InputTexture(t) => {
                    views.push((j, input_textures[*t as usize].clone()));
                    continue;
                }
            };
            let reach = match d.reaches.get(j) {
                Some(Reach::Bytes(r)) => (*r).min(size),
                None => size,
            } / 4 * 4;
            let bound = reach.next_multiple_of(BIND_ALIGN).max(BIND_ALIGN);
            let copy = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("guarded binding"),
                size: bound + GUARD_BYTES,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            gpu.queue.write_buffer(&copy, 0, &vec![0xff; (bound + GUARD_BYTES) as usize]);
            if reach > 0 {
                enc.copy_buffer_to_buffer(&buf, 0, &copy, 0, reach);
            }
            guarded.push(Guarded { binding: j, copy, original: buf, reach, write: *access == Access::Write });
        }
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: &p.params, offset: i as u64 * PARAM_SLOT, size: wgpu::BufferSize::new(PARAM_SLOT) }),
        }];
        for gd in &guarded {
            let bound = gd.reach.next_multiple_of(BIND_ALIGN).max(BIND_ALIGN);
            entries.push(wgpu::BindGroupEntry {
                binding: gd.binding as u32 + 1,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: &gd.copy, offset: 0, size: wgpu::BufferSize::new(bound) }),
            });
        }
        for (j, view) in &views {
            entries.push(wgpu::BindGroupEntry { binding: *j as u32 + 1, resource: wgpu::BindingResource::TextureView(view) });
        }
        let bind_group = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(&d.label), layout: &p.pipelines[i].get_bind_group_layout(0), entries: &entries });
        if mode == Mode::Time {
            // The copies first, then the dispatch alone.
            gpu.queue.submit([enc.finish()]);
            gpu.wait()?;
            enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("timed dispatch") });
        }
        let t = std::time::Instant::now();
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("guard band"), timestamp_writes: None });
            pass.set_pipeline(&p.pipelines[i]);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
        }
        if mode == Mode::Time {
            gpu.queue.submit([enc.finish()]);
            gpu.wait()?;
            log::info!("  {:>9.3} ms  {}", t.elapsed().as_secs_f64() * 1e3, d.label);
            continue;
        }
        // The stated range back where the pass reads it; every byte past it into the check.
        let tails: u64 = guarded.iter().map(|gd| gd.copy.size() - gd.reach).sum();
        let staging = gpu.device.create_buffer(&wgpu::BufferDescriptor { label: Some("guard check"), size: tails.max(4), usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let mut off = 0;
        for gd in &guarded {
            if gd.write && gd.reach > 0 {
                enc.copy_buffer_to_buffer(&gd.copy, 0, &gd.original, 0, gd.reach);
            }
            let tail = gd.copy.size() - gd.reach;
            enc.copy_buffer_to_buffer(&gd.copy, gd.reach, &staging, off, tail);
            off += tail;
        }
        gpu.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        gpu.wait()?;
        rx.recv().map_err(|_| Error::Gpu("guard check: readback dropped".into()))?.map_err(|e| Error::Gpu(format!("guard check: {e}")))?;
        let bytes = staging.slice(..).get_mapped_range().map_err(|e| Error::Gpu(format!("guard check: {e:?}")))?.to_vec();
        let mut off = 0usize;
        for gd in &guarded {
            let tail = (gd.copy.size() - gd.reach) as usize;
            if let Some(k) = bytes[off..off + tail].iter().position(|&b| b != 0xff) {
                return Err(Error::Gpu(format!(
                    "guard band: {} ({:?}) wrote byte {} of binding {}, past the {} bytes its launcher states",
                    d.label,
                    d.kernel,
                    gd.reach + k as u64,
                    gd.binding + 1,
                    gd.reach
                )));
            }
            off += tail;
        }
    }
    Ok(())
}
