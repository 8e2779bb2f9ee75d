//! Running a recorded [`Graph`]. Its device objects (intermediate buffers, the params buffer,
//! one bind group per dispatch) are prepared once and kept by the [`Gpu`], and readback staging
//! comes from the `Gpu`'s pool; the next pass with the same structure (the same kernels over the
//! same buffers, as every decode step of a generation is) reuses them and only rewrites params
//! and inputs, so a step records and submits without creating a single device object. A pass is
//! submitted and read back in two calls, so the next pass can be submitted in between.

use super::graph::{Access, BufRef, GTensor, Graph, PARAM_SLOT};
use super::shaders::Kernel;
use super::Gpu;
use crate::error::{Error, Result};
use std::sync::Arc;

/// What makes two passes interchangeable: kernels, and every binding by identity (an
/// intermediate by index and size, a persistent buffer by address) and access. Params, dispatch
/// sizes and input data may differ.
#[derive(PartialEq, Eq)]
pub(crate) struct Structure {
    kernels: Vec<Kernel>,
    words: Vec<u64>,
}

/// A graph's device objects, ready to be reused by a pass of the same [`Structure`].
pub(crate) struct Prepared {
    structure: Structure,
    /// The persistent buffers and textures the structure names by address, kept alive so that
    /// no other can take their address while this is cached.
    _fixed: Vec<BufRef>,
    /// Intermediate allocations (the buffer plan's slots) and each temp's slot.
    pub(super) slots: Vec<Arc<wgpu::Buffer>>,
    pub(super) slot_of: Vec<usize>,
    pub(super) params: wgpu::Buffer,
    pub(super) pipelines: Vec<Arc<wgpu::ComputePipeline>>,
    bind_groups: Vec<wgpu::BindGroup>,
    out_sizes: Vec<u64>,
}

impl Prepared {
    /// The structure it serves.
    pub(crate) fn structure(&self) -> &Structure {
        &self.structure
    }
    /// Bytes of its intermediates.
    pub(crate) fn slot_bytes(&self) -> u64 {
        self.slots.iter().map(|b| b.size()).sum()
    }
}

/// Counters of [`Gpu`]'s pass cache (`ATTT2M_PROFILE` prints them per pass).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PassCacheStats {
    /// Passes that reused a cached pass's device objects.
    pub reused: u64,
    /// Passes that prepared their own.
    pub prepared: u64,
}

/// A binding as two words of a [`Structure`]: its kind and access, then what it names (a
/// buffer's or view's address, a temporary's or input texture's index). Whole words each, so no
/// size or index can spill into another's bits (a temporary's size is in the temporaries' list).
fn bind_words(b: &BufRef, acc: Access) -> [u64; 2] {
    let w = ((acc == Access::Write) as u64) << 8;
    match b {
        BufRef::Fixed(buf) => [w, Arc::as_ptr(buf) as usize as u64],
        BufRef::Texture(view, _) => [1 | w, Arc::as_ptr(view) as usize as u64],
        BufRef::InputTexture(i) => [2 | w, *i as u64],
        BufRef::Temp(i) => [3 | w, *i as u64],
    }
}

impl Graph {
    fn structure(&self, outputs: &[&GTensor]) -> (Structure, Vec<BufRef>) {
        let mut words = Vec::with_capacity(self.temps.len() + self.dispatches.len() * 12 + outputs.len() * 3 + 3);
        let mut fixed = Vec::new();
        words.push(self.temps.len() as u64);
        for t in &self.temps {
            words.extend([t.bytes, t.init.is_some() as u64]);
        }
        let mut note = |b: &BufRef| {
            if !matches!(b, BufRef::Temp(_) | BufRef::InputTexture(_)) {
                fixed.push(b.clone());
            }
        };
        for d in &self.dispatches {
            words.push(d.bindings.len() as u64);
            for (b, acc) in &d.bindings {
                words.extend(bind_words(b, *acc));
                note(b);
            }
        }
        words.push(self.input_texture_bytes);
        words.push(outputs.len() as u64);
        for o in outputs {
            words.extend(bind_words(&o.buf, Access::Read));
            words.push(o.numel() as u64);
            note(&o.buf);
        }
        (Structure { kernels: self.dispatches.iter().map(|d| d.kernel).collect(), words }, fixed)
    }

    /// Allocates and binds everything the pass needs.
    fn prepare(&self, gpu: &Gpu, outputs: &[&GTensor], structure: Structure, fixed: Vec<BufRef>) -> Result<Prepared> {
        let plan = self.plan(outputs);
        let slots: Vec<Arc<wgpu::Buffer>> = plan.slot_bytes.iter().map(|&b| gpu.take_buffer(b)).collect::<Result<_>>()?;
        enum Resource {
            Buffer(Arc<wgpu::Buffer>, u64),
            Texture(Arc<wgpu::TextureView>),
        }
        let used = self.input_textures_used();
        let input_textures: Vec<Arc<wgpu::TextureView>> = (0..used).map(|i| gpu.input_texture(i, self.input_texture_bytes)).collect::<Result<_>>()?;
        let resolve = |b: &BufRef| -> Resource {
            match b {
                BufRef::InputTexture(i) => Resource::Texture(input_textures.get(*i as usize).expect("the graph records its input textures").clone()),
                BufRef::Temp(i) => Resource::Buffer(slots[plan.slot_of[*i]].clone(), self.temps[*i].bytes),
                BufRef::Fixed(buf) => Resource::Buffer(buf.clone(), buf.size()),
                BufRef::Texture(view, _) => Resource::Texture(view.clone()),
            }
        };
        let params = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("params"),
            size: (self.dispatches.len() as u64).max(1) * PARAM_SLOT,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut bind_groups = Vec::with_capacity(self.dispatches.len());
        let mut pipelines = Vec::with_capacity(self.dispatches.len());
        for (i, d) in self.dispatches.iter().enumerate() {
            let pipeline = gpu.pipeline(&d.kernel)?;
            let resolved: Vec<Resource> = d.bindings.iter().map(|(b, _)| resolve(b)).collect();
            for (r, (b, _)) in resolved.iter().zip(&d.bindings) {
                let Resource::Buffer(_, size) = r else { continue };
                if *size > gpu.max_binding() {
                    let what = match b {
                        BufRef::Temp(i) => self.temps[*i].name.clone(),
                        _ => "a weight".into(),
                    };
                    return Err(Error::Gpu(format!(
                        "{}: binding `{what}` is {size} bytes, over the adapter's max storage binding of {} bytes",
                        d.label,
                        gpu.max_binding()
                    )));
                }
            }
            let mut entries = vec![wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &params,
                    offset: i as u64 * PARAM_SLOT,
                    size: wgpu::BufferSize::new(PARAM_SLOT),
                }),
            }];
            for (j, r) in resolved.iter().enumerate() {
                let resource = match r {
                    Resource::Buffer(buf, size) => wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: buf,
                        offset: 0,
                        size: wgpu::BufferSize::new((*size).next_multiple_of(4)),
                    }),
                    Resource::Texture(view) => wgpu::BindingResource::TextureView(view),
                };
                entries.push(wgpu::BindGroupEntry { binding: j as u32 + 1, resource });
            }
            bind_groups.push(gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&d.label),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            }));
            pipelines.push(pipeline);
        }
        let out_sizes: Vec<u64> = outputs.iter().map(|o| (o.numel() * 4) as u64).collect();
        Ok(Prepared { structure, _fixed: fixed, slots, slot_of: plan.slot_of, params, pipelines, bind_groups, out_sizes })
    }

    /// Runs the pass and reads its outputs back: [`Graph::submit`], then [`Submitted::wait`].
    /// Returns each output's raw little-endian bytes.
    pub fn run(self, gpu: &Gpu, outputs: &[&GTensor]) -> Result<Vec<Vec<u8>>> {
        self.submit(gpu, outputs)?.wait(gpu)
    }

    /// Submits the pass: one encoder, one compute pass, the outputs copied into one staging
    /// buffer, one submit; the readback is left to [`Submitted::wait`], so the host can record
    /// and submit the next pass meanwhile (the queue runs passes in order). Device objects come
    /// from a cached pass of the same structure, else they are prepared (intermediates from the
    /// buffer plan); either way they are cached again at once, for the next pass like it. A pass a launcher refused ([`Graph::refuse`]) is an error, and nothing of it runs.
    pub fn submit(self, gpu: &Gpu, outputs: &[&GTensor]) -> Result<Submitted> {
        // A launcher refused a dispatch (an out-of-range binding, gpu/bounds.rs): run none.
        self.check()?;
        let t0 = std::time::Instant::now();
        gpu.check_health()?;
        let (structure, fixed) = self.structure(outputs);
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let cached = gpu.take_prepared(&structure);
        let reused = cached.is_some();
        gpu.count_pass(reused);
        let p = match cached {
            Some(p) => p,
            None => self.prepare(gpu, outputs, structure, fixed)?,
        };
        let t_prepared = t0.elapsed();
        for (i, t) in self.temps.iter().enumerate() {
            if let Some(init) = t.init.as_deref().filter(|b| !b.is_empty()) {
                gpu.queue.write_buffer(&p.slots[p.slot_of[i]], 0, init);
            }
        }
        let mut params = vec![0u8; self.dispatches.len().max(1) * PARAM_SLOT as usize];
        for (i, d) in self.dispatches.iter().enumerate() {
            let off = i * PARAM_SLOT as usize;
            params[off..off + d.params.len() * 4].copy_from_slice(bytemuck::cast_slice(&d.params));
        }
        gpu.queue.write_buffer(&p.params, 0, &params);

        if gpu.options.guard_band {
            // Tests only: each dispatch on guarded copies of its bindings (gpu/guard.rs).
            if let Err(e) = super::guard::run(&self, gpu, &p, super::guard::Mode::Guard) {
                gpu.keep_prepared(p);
                return Err(e);
            }
        }
        let mut encoder = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("forward") });
        if !gpu.options.guard_band {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("forward"), timestamp_writes: None });
            for (i, d) in self.dispatches.iter().enumerate() {
                pass.set_pipeline(&p.pipelines[i]);
                pass.set_bind_group(0, &p.bind_groups[i], &[]);
                pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
            }
        }
        let total: u64 = p.out_sizes.iter().sum();
        let staging = if total > 0 { Some(gpu.take_staging(total)?) } else { None };
        let mut off = 0;
        for (o, &sz) in outputs.iter().zip(&p.out_sizes) {
            let buf = match &o.buf {
                BufRef::Temp(i) => &p.slots[p.slot_of[*i]],
                BufRef::Fixed(buf) => buf,
                BufRef::Texture(..) | BufRef::InputTexture(_) => panic!("a texture is not a pass output"),
            };
            if let (Some(st), true) = (&staging, sz > 0) {
                encoder.copy_buffer_to_buffer(buf, 0, st, off, sz);
            }
            off += sz;
        }
        let t_encoded = t0.elapsed();
        let index = gpu.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            gpu.keep_prepared(p);
            // A lost device rejects everything: say that, not what it rejected.
            gpu.explain_failure()?;
            return Err(Error::Gpu(format!("forward pass rejected: {e}")));
        }
        let out_sizes = p.out_sizes.clone();
        if gpu.options.profile == 2 {
            // Profiling only: each dispatch timed alone on copies of its operands, after the pass
            // (whose results are already on their way to the staging buffer): nothing live is
            // written twice.
            gpu.device.poll(wgpu::PollType::Wait { submission_index: Some(index.clone()), timeout: None }).map_err(|e| gpu.poll_error(e))?;
            if let Err(e) = super::guard::run(&self, gpu, &p, super::guard::Mode::Time) {
                gpu.keep_prepared(p);
                return Err(e);
            }
        }
        gpu.keep_prepared(p);
        Ok(Submitted { index, staging, out_sizes, dispatches: self.dispatches.len(), reused, t0, t_prepared, t_encoded })
    }
}

/// A submitted pass whose outputs are still on the device (see [`Graph::submit`]).
pub struct Submitted {
    index: wgpu::SubmissionIndex,
    staging: Option<Arc<wgpu::Buffer>>,
    out_sizes: Vec<u64>,
    dispatches: usize,
    reused: bool,
    t0: std::time::Instant,
    t_prepared: std::time::Duration,
    t_encoded: std::time::Duration,
}

impl Submitted {
    /// Waits for this pass (not for any submitted after it) and reads its outputs back.
    pub fn wait(self, gpu: &Gpu) -> Result<Vec<Vec<u8>>> {
        let result = self.read(gpu);
        // A device lost (or an error no scope caught) meanwhile makes the readback meaningless,
        // and is what a failed readback reports (a reused pass creates nothing that would).
        if result.is_err() {
            gpu.explain_failure()?;
        }
        gpu.check_health()?;
        result
    }

    fn read(self, gpu: &Gpu) -> Result<Vec<Vec<u8>>> {
        let until = wgpu::PollType::Wait { submission_index: Some(self.index.clone()), timeout: None };
        let result = match &self.staging {
            None => {
                gpu.device.poll(until).map_err(|e| gpu.poll_error(e))?;
                vec![Vec::new(); self.out_sizes.len()]
            }
            Some(staging) => {
                let (tx, rx) = std::sync::mpsc::channel();
                staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send(r);
                });
                gpu.device.poll(until).map_err(|e| gpu.poll_error(e))?;
                rx.recv()
                    .map_err(|_| Error::Gpu("readback callback dropped".into()))?
                    .map_err(|e| Error::Gpu(format!("readback: {e}")))?;
                let view = staging.slice(..).get_mapped_range().map_err(|e| Error::Gpu(format!("readback: {e:?}")))?;
                let mut res = Vec::with_capacity(self.out_sizes.len());
                let mut off = 0usize;
                for &sz in &self.out_sizes {
                    res.push(view[off..off + sz as usize].to_vec());
                    off += sz as usize;
                }
                drop(view);
                staging.unmap();
                res
            }
        };
        if let Some(st) = self.staging {
            gpu.give_staging(st);
        }
        if gpu.options.profile > 0 {
            let s = gpu.pass_cache_stats();
            log::info!(
                "graph: {} dispatches, device objects {} in {:?}, encoded at {:?}, total {:?} (passes reused {}, prepared {})",
                self.dispatches,
                if self.reused { "reused" } else { "prepared" },
                self.t_prepared,
                self.t_encoded,
                self.t0.elapsed(),
                s.reused,
                s.prepared
            );
        }
        Ok(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each binding's words say which it is alone: before whole words, an output's element count
    /// shifted into a temporary's word made temporary 64 of one element read as temporary 0.
    #[test]
    fn binding_words_never_coincide() {
        let mut seen = std::collections::HashSet::new();
        let temps = [0usize, 1, 2, 63, 64, 65, 255, 1 << 20, (1 << 30) + 1].map(BufRef::Temp);
        let textures = [0u8, 1, 2, 64, 255].map(BufRef::InputTexture);
        for b in temps.iter().chain(&textures) {
            for acc in [Access::Read, Access::Write] {
                assert!(seen.insert(bind_words(b, acc)), "{b:?} {acc:?}");
            }
        }
    }
}
