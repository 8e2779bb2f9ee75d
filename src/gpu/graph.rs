//! A forward pass as a plan: dispatches over named buffers, recorded first, then planned
//! (intermediates assigned to reusable allocations by lifetime), then run with one command
//! encoder, one compute pass and one readback.

use super::plan::{assign, Assignment, Lifetime};
use super::shaders::Kernel;
use super::Gpu;
use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::sync::Arc;

/// Where a tensor's data lives.
#[derive(Clone, Debug)]
pub enum BufRef {
    /// An intermediate of this graph (index into its buffer table).
    Temp(usize),
    /// A persistent device buffer (weights, KV caches, uploaded inputs kept across runs).
    Fixed(Arc<wgpu::Buffer>),
}

/// A tensor on the device: a buffer and a row-major shape of 4-byte elements (f32 or u32).
#[derive(Clone, Debug)]
pub struct GTensor {
    /// Backing buffer.
    pub buf: BufRef,
    /// Shape.
    pub shape: Vec<usize>,
}

impl GTensor {
    /// Element count.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// How a dispatch uses a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    Write,
}

struct TempBuf {
    name: String,
    bytes: u64,
    init: Option<Vec<u8>>,
}

struct Dispatch {
    kernel: Kernel,
    params: Vec<u32>,
    bindings: Vec<(BufRef, Access)>,
    groups: [u32; 3],
    label: String,
}

/// A recorded forward pass. Build it with the op launchers in [`crate::ops`], then [`Graph::run`].
#[derive(Default)]
pub struct Graph {
    temps: Vec<TempBuf>,
    dispatches: Vec<Dispatch>,
    /// Launchers may pick 8-lane subgroup kernel variants (see [`crate::gpu::Gpu::subgroup8`]).
    pub subgroup8: bool,
    /// Launchers may read f16 weights as 64-bit words (see [`crate::gpu::Gpu::int64`]).
    pub int64: bool,
    /// Launchers may pick the coalesced kernel variants (see [`crate::gpu::Gpu::coalesced`]).
    pub coalesced: bool,
}

/// Size of one params slot in the shared uniform buffer (covers every adapter's offset alignment).
const PARAM_SLOT: u64 = 256;

impl Graph {
    /// An empty graph with this one's kernel-variant choices.
    pub fn empty_like(&self) -> Self {
        Graph { subgroup8: self.subgroup8, int64: self.int64, coalesced: self.coalesced, ..Self::default() }
    }

    /// An empty graph whose launchers pick the kernel variants `gpu` is fastest with.
    pub fn for_gpu(gpu: &crate::gpu::Gpu) -> Self {
        Graph { subgroup8: gpu.subgroup8, int64: gpu.int64, coalesced: gpu.coalesced, ..Self::default() }
    }

    /// Number of dispatches recorded.
    pub fn len(&self) -> usize {
        self.dispatches.len()
    }

    /// Whether nothing is recorded.
    pub fn is_empty(&self) -> bool {
        self.dispatches.is_empty()
    }

    /// A new intermediate tensor of `shape` (4-byte elements), uninitialised.
    pub fn temp(&mut self, name: impl Into<String>, shape: &[usize]) -> GTensor {
        let bytes = (shape.iter().product::<usize>().max(1) * 4) as u64;
        self.temps.push(TempBuf { name: name.into(), bytes, init: None });
        GTensor { buf: BufRef::Temp(self.temps.len() - 1), shape: shape.to_vec() }
    }

    /// An intermediate initialised from host f32 data (uploaded when the graph runs).
    pub fn input_f32(&mut self, name: impl Into<String>, shape: &[usize], data: &[f32]) -> GTensor {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "input shape/data mismatch");
        self.input_bytes(name, shape, bytemuck::cast_slice(data).to_vec())
    }

    /// An intermediate initialised from host u32 data.
    pub fn input_u32(&mut self, name: impl Into<String>, shape: &[usize], data: &[u32]) -> GTensor {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "input shape/data mismatch");
        self.input_bytes(name, shape, bytemuck::cast_slice(data).to_vec())
    }

    fn input_bytes(&mut self, name: impl Into<String>, shape: &[usize], bytes: Vec<u8>) -> GTensor {
        let t = self.temp(name, shape);
        if let BufRef::Temp(i) = t.buf {
            self.temps[i].init = Some(bytes);
        }
        t
    }

    /// Records one dispatch. `params` are the kernel's uniform words (u32 or f32 bits),
    /// `bindings` its storage buffers in binding order (from binding 1).
    pub fn dispatch(
        &mut self,
        label: impl Into<String>,
        kernel: Kernel,
        params: &[u32],
        bindings: &[(&BufRef, Access)],
        groups: [u32; 3],
    ) {
        assert!(params.len() * 4 <= PARAM_SLOT as usize, "too many params");
        assert!(groups.iter().all(|&g| g <= super::MAX_GROUPS_PER_DIM), "dispatch exceeds 65535 groups");
        self.dispatches.push(Dispatch {
            kernel,
            params: params.to_vec(),
            bindings: bindings.iter().map(|(b, a)| ((*b).clone(), *a)).collect(),
            groups,
            label: label.into(),
        });
    }

    fn lifetimes(&self, outputs: &[&GTensor]) -> Vec<Lifetime> {
        let mut lts: Vec<Lifetime> = self
            .temps
            .iter()
            .map(|t| Lifetime { bytes: t.bytes, first: if t.init.is_some() { -1 } else { i64::MAX }, last: -1 })
            .collect();
        for (step, d) in self.dispatches.iter().enumerate() {
            for (b, _) in &d.bindings {
                if let BufRef::Temp(i) = b {
                    lts[*i].first = lts[*i].first.min(step as i64);
                    lts[*i].last = lts[*i].last.max(step as i64);
                }
            }
        }
        for o in outputs {
            if let BufRef::Temp(i) = o.buf {
                lts[i].last = i64::MAX;
                lts[i].first = lts[i].first.min(self.dispatches.len() as i64);
            }
        }
        for lt in &mut lts {
            if lt.first == i64::MAX {
                lt.first = 0; // never used: give it a trivial lifetime
            }
            lt.last = lt.last.max(lt.first);
        }
        lts
    }

    /// The buffer plan: which allocation every intermediate gets, and the peak bytes.
    pub fn plan(&self, outputs: &[&GTensor]) -> Assignment {
        assign(&self.lifetimes(outputs))
    }

    /// A readable listing of the plan: every dispatch with its buffers, then the allocations.
    pub fn describe(&self, outputs: &[&GTensor]) -> String {
        let a = self.plan(outputs);
        let mut s = String::new();
        let name = |b: &BufRef| match b {
            BufRef::Temp(i) => format!("{}@slot{}", self.temps[*i].name, a.slot_of[*i]),
            BufRef::Fixed(buf) => format!("fixed[{}B]", buf.size()),
        };
        for (i, d) in self.dispatches.iter().enumerate() {
            let binds: Vec<String> = d
                .bindings
                .iter()
                .map(|(b, acc)| format!("{}{}", if *acc == Access::Write { "w:" } else { "" }, name(b)))
                .collect();
            let _ = writeln!(s, "{i:4} {:<24} {}::{} {:?} [{}]", d.label, d.kernel.shader, d.kernel.entry, d.groups, binds.join(", "));
        }
        let _ = writeln!(
            s,
            "{} dispatches, {} intermediates in {} allocations, peak intermediate memory {} bytes",
            self.dispatches.len(),
            self.temps.len(),
            a.slot_bytes.len(),
            a.peak_bytes()
        );
        s
    }

    /// Runs the pass: plan, allocate, upload inputs, one encoder, one compute pass, copy the
    /// outputs into one staging buffer, submit, wait, read back once. Returns each output's raw
    /// little-endian bytes.
    pub fn run(self, gpu: &Gpu, outputs: &[&GTensor]) -> Result<Vec<Vec<u8>>> {
        let t0 = std::time::Instant::now();
        let plan = self.plan(outputs);
        let slots: Vec<Arc<wgpu::Buffer>> =
            plan.slot_bytes.iter().map(|&b| gpu.take_buffer(b)).collect::<Result<_>>()?;
        let resolve = |b: &BufRef| -> (Arc<wgpu::Buffer>, u64) {
            match b {
                BufRef::Temp(i) => (slots[plan.slot_of[*i]].clone(), self.temps[*i].bytes),
                BufRef::Fixed(buf) => (buf.clone(), buf.size()),
            }
        };
        for (i, t) in self.temps.iter().enumerate() {
            if let Some(init) = &t.init {
                if !init.is_empty() {
                    gpu.queue.write_buffer(&slots[plan.slot_of[i]], 0, init);
                }
            }
        }
        let params_size = (self.dispatches.len() as u64).max(1) * PARAM_SLOT;
        let params_buf = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("params"),
            size: params_size,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut params = vec![0u8; params_size as usize];
        for (i, d) in self.dispatches.iter().enumerate() {
            let off = i * PARAM_SLOT as usize;
            params[off..off + d.params.len() * 4].copy_from_slice(bytemuck::cast_slice(&d.params));
        }
        gpu.queue.write_buffer(&params_buf, 0, &params);

        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut bind_groups = Vec::with_capacity(self.dispatches.len());
        let mut pipelines = Vec::with_capacity(self.dispatches.len());
        for (i, d) in self.dispatches.iter().enumerate() {
            let pipeline = gpu.pipeline(&d.kernel)?;
            let layout = pipeline.get_bind_group_layout(0);
            let resolved: Vec<(Arc<wgpu::Buffer>, u64)> = d.bindings.iter().map(|(b, _)| resolve(b)).collect();
            for ((_, size), (b, _)) in resolved.iter().zip(&d.bindings) {
                if *size > gpu.max_binding() {
                    let what = match b {
                        BufRef::Temp(i) => self.temps[*i].name.clone(),
                        BufRef::Fixed(_) => "a weight".into(),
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
                    buffer: &params_buf,
                    offset: i as u64 * PARAM_SLOT,
                    size: wgpu::BufferSize::new(PARAM_SLOT),
                }),
            }];
            for (j, (buf, size)) in resolved.iter().enumerate() {
                entries.push(wgpu::BindGroupEntry {
                    binding: j as u32 + 1,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: buf,
                        offset: 0,
                        size: wgpu::BufferSize::new((*size).next_multiple_of(4)),
                    }),
                });
            }
            bind_groups.push(gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&d.label),
                layout: &layout,
                entries: &entries,
            }));
            pipelines.push(pipeline);
        }

        let out_sizes: Vec<u64> = outputs.iter().map(|o| (o.numel() * 4) as u64).collect();
        let staging_size: u64 = out_sizes.iter().sum::<u64>().max(4);
        let staging = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: staging_size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if std::env::var("ATTT2M_PROFILE").as_deref() == Ok("2") {
            // Profiling only: each dispatch in its own submission, timed.
            for (i, d) in self.dispatches.iter().enumerate() {
                let t = std::time::Instant::now();
                let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
                    pass.set_pipeline(&pipelines[i]);
                    pass.set_bind_group(0, &bind_groups[i], &[]);
                    pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
                }
                gpu.queue.submit([enc.finish()]);
                gpu.wait()?;
                eprintln!("  {:>9.3} ms  {}", t.elapsed().as_secs_f64() * 1e3, d.label);
            }
        }
        let mut encoder = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("forward") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("forward"), timestamp_writes: None });
            for (i, d) in self.dispatches.iter().enumerate() {
                pass.set_pipeline(&pipelines[i]);
                pass.set_bind_group(0, &bind_groups[i], &[]);
                pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
            }
        }
        let mut off = 0;
        for (o, &sz) in outputs.iter().zip(&out_sizes) {
            let (buf, _) = resolve(&o.buf);
            if sz > 0 {
                encoder.copy_buffer_to_buffer(&buf, 0, &staging, off, sz);
            }
            off += sz;
        }
        let t_encoded = t0.elapsed();
        gpu.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("forward pass rejected: {e}")));
        }
        let result = if outputs.is_empty() {
            gpu.wait()?;
            Vec::new()
        } else {
            let (tx, rx) = std::sync::mpsc::channel();
            staging.map_async(wgpu::MapMode::Read, .., move |r| {
                let _ = tx.send(r);
            });
            gpu.wait()?;
            rx.recv()
                .map_err(|_| Error::Gpu("readback callback dropped".into()))?
                .map_err(|e| Error::Gpu(format!("readback: {e}")))?;
            let view = staging.get_mapped_range(..).map_err(|e| Error::Gpu(format!("readback: {e:?}")))?;
            let mut res = Vec::with_capacity(outputs.len());
            let mut off = 0usize;
            for &sz in &out_sizes {
                res.push(view[off..off + sz as usize].to_vec());
                off += sz as usize;
            }
            drop(view);
            staging.unmap();
            res
        };
        gpu.recycle(slots);
        if std::env::var_os("ATTT2M_PROFILE").is_some() {
            eprintln!("graph: {} dispatches, encoded in {:?}, total {:?}", self.dispatches.len(), t_encoded, t0.elapsed());
        }
        Ok(result)
    }

    /// [`Graph::run`] with every output decoded as f32.
    pub fn run_f32(self, gpu: &Gpu, outputs: &[&GTensor]) -> Result<Vec<Vec<f32>>> {
        Ok(self.run(gpu, outputs)?.into_iter().map(|b| bytemuck::pod_collect_to_vec::<u8, f32>(&b)).collect())
    }
}
