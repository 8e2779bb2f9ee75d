//! The device with the adapter's own limits (chosen in `adapter.rs`), its capability flags, the
//! pipeline cache and persistent uploads; textures (`textures.rs`) and the pools of intermediate
//! and readback buffers and the cached pass (`pool.rs`) are its other parts.

use super::pass::{PassCacheStats, Prepared};
use super::textures::TextureUploads;
use super::options::{AdapterProfile, RuntimeOptions};
use super::shaders::{expand, Kernel};
use super::weights::{write_rows, GpuWeight, WeightDType, WeightMemory};
use crate::error::{Error, Result};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// A device and everything cached on it. Create one per process and share it.
pub struct Gpu {
    /// The wgpu device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Adapter name, driver and backend.
    pub info: wgpu::AdapterInfo,
    /// The limits we requested (the adapter's own).
    pub limits: wgpu::Limits,
    /// Which kernels get wgpu's injected bounds checks (`ATTT2M_CHECKED`; see [`Gpu::is_checked`]).
    pub checks: BoundsChecks,
    /// The subgroup width the subgroup kernel variants are built for, or 0 for none: the
    /// adapter's subgroup size where it is fixed (`subgroup_min_size == subgroup_max_size`) at one
    /// of [`crate::gpu::shaders::LANE_WIDTHS`] dividing the workgroup size (llvmpipe: 4, 8 or 16
    /// by `LP_NATIVE_VECTOR_WIDTH`). Adapters whose size varies at run time get the portable and
    /// coalesced families. `ATTT2M_SUBGROUPS=0` turns them off.
    pub lanes: u32,
    /// Where the adapter reports one fixed subgroup size but executes another (measured by a
    /// probe when the device opens), what was seen: the kernels are built for what runs.
    pub lanes_note: Option<String>,
    /// Whether shaders have subgroup operations at all (any subgroup size, fixed or not): the
    /// coalesced family then reduces within subgroups first (`gemv_coop` with `SG_REDUCE`).
    /// `ATTT2M_SUBGROUPS=0` turns this off.
    pub subgroup_ops: bool,
    /// Whether shaders have 64-bit integers: f16 weights are then read four halves per 64-bit
    /// load. `ATTT2M_INT64=0` turns this off.
    pub int64: bool,
    /// Whether the GEMV and the subgroup matmuls read weights 32 bytes per load (`gemv_wide`,
    /// `W_WIDE`), where the subgroup kernels run and shaders have 64-bit integers (llvmpipe).
    /// `ATTT2M_WIDE=0` turns this off.
    pub wide: bool,
    /// Whether kernels without weights move 32-byte words where views are 8-aligned (`LN_X8`
    /// layernorm, the 64-bit-word attention and copies): a CPU-device variant (the
    /// [`AdapterProfile::Cpu`] profile with 64-bit integers), made for llvmpipe's per-lane loads.
    pub words32: bool,
    /// The device class whose choices run: by device type, or forced
    /// ([`RuntimeOptions::adapter_profile`], never `Auto` here).
    pub profile: AdapterProfile,
    /// Whether, with [`Gpu::wide`], weight matrices whose rows are whole 32-value chunks are
    /// stored interleaved ([`GpuWeight::interleaved`]), so a GEMV subgroup streams one run of
    /// memory instead of 64 rows. `ATTT2M_INTERLEAVE=0` turns this off.
    pub interleave: bool,
    /// Whether interleaved matrices, and conv weights with whole 16-channel blocks, go into
    /// textures ([`crate::gpu::WeightMemory::Texture`]) on CPU devices, read as read-only storage
    /// textures: llvmpipe loads a texel with one straight-line load per lane, 4-8x the bytes
    /// per second of its storage-buffer loads.
    /// `ATTT2M_TEXTURES=0` turns this off.
    pub textures: bool,
    /// Whether, with [`Gpu::textures`], KV caches and the words' K/V of head dim 64 are textures too
    /// ([`Gpu::state_texture`], `Backend::kv_cache`): the attention kernels' key and value loads
    /// are then texel loads. `ATTT2M_KV_TEXTURES=0` turns this off.
    pub kv_textures: bool,
    /// Whether, with [`Gpu::textures`], kernels whose output only feeds a matmul write its input
    /// texture themselves instead of leaving it to a copy (`Graph::fuse_texture_outputs`).
    /// `ATTT2M_FUSE_TEXTURES=0` turns this off.
    pub fuse_textures: bool,
    /// Whether to prefer the coalesced kernel family, where neighbouring invocations read
    /// neighbouring addresses: on by default on GPUs (any adapter that is not a CPU), off on CPU
    /// devices, whose invocations stream best one row each. `ATTT2M_COALESCED=0/1` overrides.
    pub coalesced: bool,
    /// Whether persistent buffers are written in place through a mapping at creation (CPU
    /// devices, whose buffers are host memory: one write of each weight, no staging copy).
    /// `ATTT2M_DIRECT_UPLOAD=0` turns this off.
    pub direct_upload: bool,
    pub(super) pipelines: Mutex<HashMap<Kernel, Arc<wgpu::ComputePipeline>>>,
    pub(super) pool: Mutex<Vec<Arc<wgpu::Buffer>>>,
    /// Readback staging buffers not in use (a pipelined decode has two in flight).
    pub(super) staging: Mutex<Vec<Arc<wgpu::Buffer>>>,
    /// Recent passes' device objects (newest last), for the next pass of the same structure.
    pub(super) prepared: Mutex<Vec<Prepared>>,
    pub(super) pass_stats: Mutex<PassCacheStats>,
    /// The upload buffers of [`Gpu::weight_texture`]; dropped when a pass runs.
    pub(super) texture_upload: Mutex<TextureUploads>,
    /// The input textures of [`Gpu::input_texture`] and their sizes.
    pub(super) input_textures: Mutex<[Option<super::textures::SizedView>; 2]>,
    /// The options it was opened with.
    pub options: RuntimeOptions,
    /// Device loss and errors no scope caught ([`Gpu::check_health`]).
    pub(super) faults: Arc<Mutex<super::memory::Faults>>,
}


/// The width the subgroup kernels are built for ([`Gpu::lanes`]) and, where the adapter's report
/// and the probe disagree, what each said: the adapter's fixed size is used only when the probe
/// (`gpu/probe.rs`) sees subgroups of exactly that width; one uniform width the kernels are built
/// for is used in its place; anything else gets no subgroup kernels.
fn executed_lanes(device: &wgpu::Device, queue: &wgpu::Queue, info: &wgpu::AdapterInfo, subgroup_ops: bool) -> Result<(u32, Option<String>)> {
    let reported = super::adapter::fixed_lanes(info, subgroup_ops);
    if reported == 0 {
        return Ok((0, None));
    }
    let runs = super::probe::executed_width(device, queue)?;
    Ok(match runs {
        Some(n) if n == reported => (n, None),
        Some(n) if super::shaders::LANE_WIDTHS.contains(&n) && super::WG.is_multiple_of(n) => {
            (n, Some(format!("the adapter reports subgroups of {reported} lanes but executes {n}")))
        }
        Some(n) => (0, Some(format!("the adapter reports subgroups of {reported} lanes but executes {n}, a width no kernel is built for"))),
        None => (0, Some(format!("the adapter reports subgroups of {reported} lanes but its subgroups differ in width or numbering"))),
    })
}

/// Which shader modules wgpu compiles with its injected bounds checks (`ATTT2M_CHECKED`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoundsChecks {
    /// The default: every kernel but those of [`crate::gpu::shaders::UNCHECKED_SHADERS`], whose launchers
    /// check every binding's range (`gpu/bounds.rs`).
    Launchers,
    /// Every kernel (`ATTT2M_CHECKED=1`).
    All,
    /// None (`ATTT2M_CHECKED=0`; to measure what the checks cost): the kernels without launcher
    /// range checks (the gather, whose indices come from device memory) then trust their
    /// indices to be in range, as the engine's own maps are. Made only by the `unsafe`
    /// [`BoundsChecks::none`].
    None(Unchecked),
}

/// The token [`BoundsChecks::None`] carries: only [`BoundsChecks::none`] makes one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unchecked(());

impl BoundsChecks {
    /// No injected bounds checks in any kernel.
    ///
    /// # Safety
    /// Every kernel then trusts every index it computes or reads: the launchers' stated ranges
    /// hold for the engine's own kernels and maps, but a kernel reading indices from device memory
    /// (the gather) can then read or write outside its buffers if those indices are wrong.
    /// For measuring what the checks cost, not for untrusted input.
    pub unsafe fn none() -> BoundsChecks {
        BoundsChecks::None(Unchecked(()))
    }
}


/// A family of kernel variants (see [`Gpu::lanes`] and [`Gpu::coalesced`] for which one a
/// device gets by default).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelFamily {
    /// Plain kernels; each invocation streams its own rows (what CPU devices run best).
    Portable,
    /// Neighbouring invocations read neighbouring addresses (what GPUs run best).
    Coalesced,
    /// Subgroup broadcasts, built for the adapter's fixed subgroup width (llvmpipe: 4, 8 or 16 lanes).
    Subgroup,
}

impl KernelFamily {
    /// Every family, in table order.
    pub const ALL: [KernelFamily; 3] = [KernelFamily::Portable, KernelFamily::Coalesced, KernelFamily::Subgroup];

    /// Its name in tables.
    pub fn label(self) -> &'static str {
        match self {
            KernelFamily::Portable => "portable",
            KernelFamily::Coalesced => "coalesced",
            KernelFamily::Subgroup => "subgroup",
        }
    }
}

impl Gpu {
    /// Opens a device with the CLI's options ([`RuntimeOptions::from_env`]): `want` (or
    /// `$ATTT2M_ADAPTER` when `want` is None) picks the first adapter whose name contains it,
    /// case-insensitively; otherwise a real GPU is preferred over a CPU one.
    pub fn new(want: Option<&str>) -> Result<Gpu> {
        Gpu::with_options(&RuntimeOptions::from_env_with_adapter(want)?)
    }

    /// Opens a device on the adapter `opts.adapter` picks, with `opts`.
    pub fn with_options(opts: &RuntimeOptions) -> Result<Gpu> {
        // A kernel development directory must hold every shader (no silent fall back).
        super::shaders::load_shader_dir(opts.shader_dir.as_deref())?;
        let adapter = super::adapter::pick(&opts.adapter, opts.allow_gl, opts.backends)?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let features = adapter.features();
        // Storage buffers that are also mappable live in host-visible memory: only CPU devices,
        // where all memory is, get them.
        let direct_upload = info.device_type == wgpu::DeviceType::Cpu && features.contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS) && opts.direct_upload;
        // f16 weights are unpacked from u32 pairs, so `shader-f16` is not needed.
        let mut wanted = required_features();
        if direct_upload {
            wanted |= wgpu::Features::MAPPABLE_PRIMARY_BUFFERS;
        }
        let desc = wgpu::DeviceDescriptor {
            label: Some("attt2m"),
            required_features: features & wanted,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| Error::Gpu(format!("request_device on `{}`: {e}", info.name)))?;
        // Our own device: its uncaptured errors and its loss are ours to record.
        let faults = super::memory::watch(&device);
        Gpu::on_device(device, queue, info, opts, faults)
    }

    /// Runs on an application's own device and queue (of the adapter `info` describes): the
    /// kernels use what the device was created with (its features and limits: request
    /// [`required_features`] and at least [`required_limits`], best the adapter's own limits).
    /// The application's handlers stay in place: the engine installs none, and only errors
    /// inside its own error scopes (its allocations, pipelines and passes) are its failures, so
    /// an application error on the shared device leaves the model working. A device below
    /// [`required_limits`] is refused naming the limit; one without the fast kernels' features
    /// is logged (`log::warn!`) and runs the portable kernels.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo, opts: &RuntimeOptions) -> Result<Gpu> {
        check_limits(&device.limits(), &info)?;
        let missing = required_features() - device.features();
        if !missing.is_empty() {
            log::warn!("attt2m: the device on `{}` lacks {missing:?}: the portable kernels run (several times slower); request attt2m::gpu::required_features()", info.name);
        }
        Gpu::on_device(device, queue, info, opts, Default::default())
    }

    fn on_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo, opts: &RuntimeOptions, faults: Arc<Mutex<super::memory::Faults>>) -> Result<Gpu> {
        super::shaders::load_shader_dir(opts.shader_dir.as_deref())?;
        let features = device.features();
        let limits = device.limits();
        let checks = opts.bounds_checks;
        let cpu_device = info.device_type == wgpu::DeviceType::Cpu;
        let profile = match opts.adapter_profile {
            AdapterProfile::Auto if cpu_device => AdapterProfile::Cpu,
            AdapterProfile::Auto => AdapterProfile::Gpu,
            forced => forced,
        };
        // The CPU-device layouts and word sizes follow the profile, not the capability: a GPU
        // with 64-bit shader integers still gets vec4 loads, row-major buffers, staged uploads.
        let cpu = profile == AdapterProfile::Cpu;
        let direct_upload = cpu && cpu_device && features.contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS) && opts.direct_upload;
        let subgroup_ops = features.contains(wgpu::Features::SUBGROUP) && opts.subgroups && profile != AdapterProfile::Portable;
        let (lanes, lanes_note) = executed_lanes(&device, &queue, &info, subgroup_ops)?;
        let int64 = features.contains(wgpu::Features::SHADER_INT64) && opts.int64 && profile != AdapterProfile::Portable;
        let wide = lanes != 0 && int64 && opts.wide;
        let words32 = cpu && int64;
        let interleave = wide && cpu && opts.interleave;
        let textures = interleave && cpu && opts.textures;
        let kv_textures = textures && opts.kv_textures;
        let fuse_textures = textures && opts.fuse_textures;
        let coalesced = opts.coalesced.unwrap_or(profile == AdapterProfile::Gpu);
        Ok(Gpu {
            device, queue, info, limits, checks, lanes, lanes_note, subgroup_ops, int64, wide, words32, interleave, profile, textures, kv_textures, fuse_textures, coalesced, direct_upload,
            options: opts.clone(),
            pipelines: Mutex::new(HashMap::new()),
            pool: Mutex::new(Vec::new()),
            staging: Mutex::new(Vec::new()),
            prepared: Mutex::new(Vec::new()),
            texture_upload: Mutex::new(TextureUploads::default()),
            input_textures: Mutex::new([None, None]),
            pass_stats: Mutex::new(PassCacheStats::default()),
            faults,
        })
    }

    /// One line naming the adapter, backend and driver.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?}, driver {} {})",
            self.info.name, self.info.backend, self.info.device_type, self.info.driver, self.info.driver_info
        )
    }

    /// The compiled pipeline of `kernel`, built once and cached.
    pub fn pipeline(&self, kernel: &Kernel) -> Result<Arc<wgpu::ComputePipeline>> {
        if let Some(p) = self.pipelines.lock().unwrap().get(kernel) {
            return Ok(p.clone());
        }
        let src = expand(kernel);
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let desc = wgpu::ShaderModuleDescriptor { label: Some(kernel.shader), source: wgpu::ShaderSource::Wgsl(src.into()) };
        let module = if self.is_checked(kernel) {
            self.device.create_shader_module(desc)
        } else {
            // SAFETY: `unchecked()` drops wgpu's index clamping, loop bounding and integer-division
            // guards. The kernel's launcher gives `Graph::dispatch` the range of every binding,
            // from the same values it writes into the params, and the kernel indexes within them
            // (rows and columns clamped or guarded against those params; local arrays by
            // constants or by a head dim the launcher bounds); a dispatch whose range runs past
            // what is bound is never recorded (gpu/bounds.rs; tests/ops/bindings.rs tries each
            // launcher), and only launchers record dispatches (`Graph::dispatch` is
            // crate-private). Every division is by a constant, by a count the early return has
            // shown non-zero, or by a param the launcher refuses at zero or past u32::MAX (the
            // conv's upsampling, a split's rows per batch, axpby's broadcast length), and every
            // loop counts up to a param those ranges keep far below u32::MAX. With
            // `ATTT2M_CHECKED=0` (measurement only) the gather too, its map then trusted.
            unsafe { self.device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
        };
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.entry),
            layout: None,
            module: &module,
            entry_point: Some(kernel.entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("kernel {kernel:?} failed to compile: {e}")));
        }
        let p = Arc::new(pipeline);
        self.pipelines.lock().unwrap().insert(*kernel, p.clone());
        Ok(p)
    }

    /// Whether `kernel`'s module is compiled with wgpu's bounds checks (see [`BoundsChecks`]).
    pub fn is_checked(&self, kernel: &Kernel) -> bool {
        match self.checks {
            BoundsChecks::All => true,
            BoundsChecks::None(_) => false,
            BoundsChecks::Launchers => !super::shaders::compiled_unchecked(kernel),
        }
    }

    /// The kernels compiled so far (each variant once).
    pub fn compiled_kernels(&self) -> Vec<Kernel> {
        self.pipelines.lock().unwrap().keys().copied().collect()
    }

    /// Largest storage binding the device accepts, in bytes.
    pub fn max_binding(&self) -> u64 {
        self.limits.max_storage_buffer_binding_size
    }

    /// A storage buffer initialised with `bytes` (size rounded up to 4).
    pub fn upload_bytes(&self, label: &str, bytes: &[u8]) -> Result<Arc<wgpu::Buffer>> {
        self.filled_buffer(label, bytes.len() as u64, |mut out| out.slice(..bytes.len()).copy_from_slice(bytes))
    }

    /// A persistent storage buffer of `len` bytes (rounded up to 4, the tail zeroed) whose
    /// contents `fill` writes: straight into the buffer's memory with [`Gpu::direct_upload`],
    /// else into the queue's staging memory. Either way the data is written once, with no
    /// intermediate copy (model load is bound by first touches of fresh memory).
    pub fn filled_buffer(&self, label: &str, len: u64, fill: impl FnOnce(wgpu::WriteOnly<'_, [u8]>)) -> Result<Arc<wgpu::Buffer>> {
        let size = len.max(4).next_multiple_of(4);
        if size > self.max_binding() {
            return Err(Error::Gpu(format!(
                "`{label}` needs {size} bytes in one binding; this adapter allows {} (max_storage_buffer_binding_size)",
                self.max_binding()
            )));
        }
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC;
        if self.direct_upload {
            let buf = self.allocate(label, size, || {
                self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage: usage | wgpu::BufferUsages::MAP_WRITE,
                    mapped_at_creation: true,
                })
            })?;
            {
                // Mapped at creation, the buffer reads as zeros until written.
                let mut view =
                    buf.slice(..).get_mapped_range_mut().map_err(|e| Error::Gpu(format!("`{label}`: mapping at creation: {e:?}")))?;
                fill(view.slice(..len as usize));
            }
            buf.unmap();
            return Ok(Arc::new(buf));
        }
        let buf = self.allocate(label, size, || self.device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false }))?;
        {
            let mut view = self
                .queue
                .write_buffer_with(&buf, 0, wgpu::BufferSize::new(size).expect("size >= 4"))
                .ok_or_else(|| Error::Gpu(format!("`{label}`: no staging memory for {size} bytes")))?;
            let mut out = view.slice(..);
            if size > len {
                out.slice(len as usize..).fill(0);
            }
            fill(out.into_slice(..len as usize));
        }
        // Large uploads are staged by the queue; flush so staging memory does not pile up.
        if size > 32 << 20 {
            self.queue.submit([]);
            let _ = self.device.poll(wgpu::PollType::wait_indefinitely());
        }
        Ok(Arc::new(buf))
    }

    /// A zero-filled persistent storage buffer of `floats` f32s (KV caches and other state).
    pub fn zeros(&self, label: &str, floats: usize) -> Result<Arc<wgpu::Buffer>> {
        self.filled_buffer(label, floats as u64 * 4, |mut out| out.fill(0))
    }

    /// Uploads a `[rows, cols]` weight matrix, padding rows to a multiple of 4.
    pub fn weight(&self, label: &str, data: &[f32], rows: usize, cols: usize, dtype: WeightDType) -> Result<GpuWeight> {
        let stride = cols.next_multiple_of(4);
        let len = (rows * stride * dtype.bytes()) as u64;
        let buf = self.filled_buffer(label, len, |out| write_rows(data, rows, cols, stride, dtype, false, out))?;
        Ok(GpuWeight { store: WeightMemory::Buffer(buf), rows, cols, stride, dtype, interleaved: false })
    }

    /// Uploads a `[rows, cols]` weight matrix in the interleaved layout of the 32-byte-word
    /// kernels (see [`GpuWeight::interleaved`]); `cols` must be a multiple of 32.
    pub fn weight_interleaved(&self, label: &str, data: &[f32], rows: usize, cols: usize, dtype: WeightDType) -> Result<GpuWeight> {
        assert!(cols.is_multiple_of(32), "{label}: the interleaved layout needs a multiple of 32 columns, got {cols}");
        let len = (rows.next_multiple_of(super::weights::INTERLEAVE_ROWS) * cols * dtype.bytes()) as u64;
        let buf = self.filled_buffer(label, len, |out| write_rows(data, rows, cols, cols, dtype, true, out))?;
        Ok(GpuWeight { store: WeightMemory::Buffer(buf), rows, cols, stride: cols, dtype, interleaved: true })
    }

    /// Waits until the queue is idle, pending buffer writes (weight uploads) included.
    pub fn wait(&self) -> Result<()> {
        self.queue.submit([]);
        self.device.poll(wgpu::PollType::wait_indefinitely()).map(|_| ()).map_err(|e| self.poll_error(e))
    }
}


/// The device features the fast kernels use: subgroup operations and 64-bit shader integers
/// (without them the portable kernels run). Request those of them the adapter has.
pub fn required_features() -> wgpu::Features {
    wgpu::Features::SUBGROUP | wgpu::Features::SHADER_INT64
}

/// The least a device must allow for every kernel to run (bindings per kernel, workgroup size,
/// workgroup memory); request the adapter's own limits for the largest models and batches
/// (a binding must hold the largest weight matrix).
pub fn required_limits() -> wgpu::Limits {
    wgpu::Limits {
        max_storage_buffers_per_shader_stage: 6,
        max_storage_textures_per_shader_stage: 3,
        max_compute_invocations_per_workgroup: super::WG,
        max_compute_workgroup_size_x: super::WG,
        max_compute_workgroup_storage_size: 6144,
        ..wgpu::Limits::downlevel_defaults()
    }
}

/// Refuses a device below [`required_limits`], naming the first limit short.
fn check_limits(have: &wgpu::Limits, info: &wgpu::AdapterInfo) -> Result<()> {
    let need = required_limits();
    let mut short = None;
    need.check_limits_with_fail_fn(have, true, |name, want, got| {
        short.get_or_insert(format!("{name} is {got}, the kernels need at least {want}"));
    });
    match short {
        Some(why) => Err(Error::Gpu(format!("the device on `{}` is below attt2m::gpu::required_limits(): {why}", info.name))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_texture(gpu: &Gpu, texture: &wgpu::Texture) -> Vec<u8> {
        let row = texture.width() as u64 * 16;
        let buf = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: row * texture.height() as u64,
            usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        enc.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buf,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row as u32), rows_per_image: Some(texture.height()) },
            },
            texture.size(),
        );
        gpu.queue.submit([enc.finish()]);
        read_back(gpu, &buf)
    }

    fn read_back(gpu: &Gpu, buf: &wgpu::Buffer) -> Vec<u8> {
        let staging = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: buf.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(buf, 0, &staging, 0, buf.size());
        gpu.queue.submit([enc.finish()]);
        staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.expect("map"));
        gpu.wait().unwrap();
        let v = staging.slice(..).get_mapped_range().unwrap().to_vec();
        v
    }

    /// Both upload paths (in place through a mapping, and through the queue's staging memory)
    /// give the packed rows: f32 or f16, each row padded with zeros to a multiple of 4 (or
    /// interleaved, padding rows zero), and a byte length rounded up to 4 with a zero tail.
    #[test]
    fn direct_and_staged_uploads_write_the_same_bytes() {
        let mut gpu = Gpu::new(None).unwrap();
        if gpu.info.device_type == wgpu::DeviceType::Cpu {
            assert!(gpu.direct_upload, "a CPU adapter with MAPPABLE_PRIMARY_BUFFERS uploads in place");
        }
        let paths: Vec<bool> = if gpu.direct_upload { vec![true, false] } else { vec![false] };
        let (rows, cols) = (5, 7);
        let data: Vec<f32> = (0..rows * cols).map(|i| (i as f32 - 11.0) * 0.37).collect();
        for direct in paths {
            gpu.direct_upload = direct;
            for dtype in [WeightDType::F32, WeightDType::F16] {
                let w = gpu.weight("w", &data, rows, cols, dtype).unwrap();
                let got = read_back(&gpu, w.buffer("test"));
                let mut want = Vec::new();
                for r in 0..rows {
                    for c in 0..8 {
                        let v = if c < cols { data[r * cols + c] } else { 0.0 };
                        match dtype {
                            WeightDType::F32 => want.extend_from_slice(&v.to_le_bytes()),
                            WeightDType::F16 => want.extend_from_slice(&half::f16::from_f32(v).to_bits().to_le_bytes()),
                        }
                    }
                }
                assert_eq!(got, want, "{dtype:?} weight, direct={direct}");
            }
            // Interleaved: 70 rows of 32 -> two 64-row groups, block (row, b) at its place, the
            // 58 padding rows zero on both paths.
            let (rows, cols) = (70, 32);
            let data: Vec<f32> = (0..rows * cols).map(|i| (i as f32 - 900.0) * 0.01).collect();
            for dtype in [WeightDType::F32, WeightDType::F16] {
                let w = gpu.weight_interleaved("w", &data, rows, cols, dtype).unwrap();
                let got = read_back(&gpu, w.buffer("test"));
                let bytes = dtype.bytes();
                let mut want = vec![0u8; 128 * cols * bytes];
                for r in 0..rows {
                    for c in 0..cols {
                        let block = ((r / 64) * (cols / 16) + c / 16) * 64 + (r % 8) * 8 + (r / 8) % 8;
                        let at = (block * 16 + c % 16) * bytes;
                        let v = data[r * cols + c];
                        match dtype {
                            WeightDType::F32 => want[at..at + 4].copy_from_slice(&v.to_le_bytes()),
                            WeightDType::F16 => want[at..at + 2].copy_from_slice(&half::f16::from_f32(v).to_bits().to_le_bytes()),
                        }
                    }
                }
                assert_eq!(got, want, "interleaved {dtype:?} weight, direct={direct}");
                // The texture store: the same bytes in order, the last texture row zero-padded.
                let t = gpu.weight_texture("w", &data, rows, cols, dtype).unwrap();
                let WeightMemory::Texture { texture, bytes: tex_bytes, .. } = &t.store else { panic!("a texture weight") };
                let got = read_texture(&gpu, texture);
                assert_eq!(got.len() as u64, *tex_bytes);
                assert_eq!(texture.width() as usize, super::super::weights::texture_row());
                want.resize(got.len(), 0);
                assert_eq!(got, want, "interleaved {dtype:?} weight in a texture, direct={direct}");
            }
            let odd = gpu.upload_bytes("odd", &[1, 2, 3, 4, 5, 6, 7]).unwrap();
            assert_eq!(read_back(&gpu, &odd), vec![1, 2, 3, 4, 5, 6, 7, 0], "direct={direct}");
            let z = gpu.zeros("z", 3).unwrap();
            assert_eq!(read_back(&gpu, &z), vec![0u8; 12], "direct={direct}");
        }
    }
}
