//! Adapter selection, the device with the adapter's own limits, the pipeline cache and a pool
//! of reusable intermediate buffers.

use super::pass::{PassCacheStats, Prepared};
use super::shaders::{expand, Kernel};
use super::weights::{write_rows, GpuWeight, WeightDType, WeightStore};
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
    /// Whether the device has `shader-f16` (f16 storage is also available without it, packed).
    pub has_f16: bool,
    /// Whether wgpu injects bounds checks into the kernels (`ATTT2M_CHECKED=1`). Off by default:
    /// every launcher checks shapes before recording, and the checks cost throughput on CPUs.
    pub checked: bool,
    /// The subgroup width the subgroup kernel variants are built for, or 0 for none: the
    /// adapter's subgroup size where it is fixed (`subgroup_min_size == subgroup_max_size`) at one
    /// of [`crate::gpu::shaders::LANE_WIDTHS`] dividing the workgroup size (llvmpipe: 4, 8 or 16
    /// by `LP_NATIVE_VECTOR_WIDTH`). Adapters whose size varies at run time get the portable and
    /// coalesced families. `ATTT2M_SUBGROUPS=0` turns them off.
    pub lanes: u32,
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
    /// Whether, with [`Gpu::wide`], weight matrices whose rows are whole 32-value chunks are
    /// stored interleaved ([`GpuWeight::interleaved`]), so a GEMV subgroup streams one run of
    /// memory instead of 64 rows. `ATTT2M_INTERLEAVE=0` turns this off.
    pub interleave: bool,
    /// Whether interleaved matrices, and conv weights with whole 16-channel blocks, go into
    /// textures ([`crate::gpu::WeightStore::Texture`]) on CPU devices, read as read-only storage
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
    pipelines: Mutex<HashMap<Kernel, Arc<wgpu::ComputePipeline>>>,
    pool: Mutex<Vec<Arc<wgpu::Buffer>>>,
    /// Readback staging buffers not in use (a pipelined decode has two in flight).
    staging: Mutex<Vec<Arc<wgpu::Buffer>>>,
    /// The last pass's device objects, for the next pass of the same structure.
    prepared: Mutex<Option<Prepared>>,
    pass_stats: Mutex<PassCacheStats>,
    /// The upload buffers of [`Gpu::weight_texture`]; dropped when a pass runs.
    texture_upload: Mutex<TextureUploads>,
    /// The input textures of [`Gpu::input_texture`] and their sizes.
    input_textures: Mutex<[Option<(Arc<wgpu::TextureView>, u64)>; 2]>,
}

/// Two upload buffers used in turn, so that one matrix is written while the previous one is
/// copied into its texture: reused (their memory is touched once, not once per matrix), each with
/// the submission of its last copy.
#[derive(Default)]
struct TextureUploads {
    bufs: [Option<(wgpu::Buffer, wgpu::SubmissionIndex)>; 2],
    /// The one whose copy was submitted longer ago.
    next: usize,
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
    /// 8-lane subgroup broadcasts (llvmpipe).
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

/// Every adapter wgpu can see, as `(name, backend, device type)`.
pub fn list_adapters() -> Vec<wgpu::AdapterInfo> {
    let instance = instance();
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(|a| a.get_info())
        .collect()
}

/// An instance over the compute-capable native backends (Vulkan, Metal, DX12); `WGPU_BACKEND`
/// overrides (`WGPU_BACKEND=gl`: OpenGL 4.3+ / GLES 3.1 compute, e.g. Mesa's llvmpipe). GL is not
/// chosen by default: it has no subgroups, so only the portable kernels run there.
fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        desc.backends = wgpu::Backends::PRIMARY;
    }
    wgpu::Instance::new(desc)
}

impl Gpu {
    /// Opens a device. `want` (or `$ATTT2M_ADAPTER` when `want` is None) picks the first adapter
    /// whose name contains it, case-insensitively; otherwise a real GPU is preferred over a CPU one.
    pub fn new(want: Option<&str>) -> Result<Gpu> {
        let env = std::env::var("ATTT2M_ADAPTER").ok();
        let want = want.map(str::to_string).or(env).filter(|s| !s.is_empty());
        let instance = instance();
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        // GL adapters only where asked for (`WGPU_BACKEND=gl`): without subgroups they run the
        // portable kernels.
        let gl_ok = std::env::var_os("WGPU_BACKEND").is_some() || std::env::var_os("ATTT2M_ALLOW_GL").is_some();
        let adapters: Vec<_> = adapters.into_iter().filter(|a| a.get_info().backend != wgpu::Backend::Gl || gl_ok).collect();
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        let adapter = match &want {
            Some(w) => {
                let wl = w.to_lowercase();
                adapters
                    .into_iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&wl))
                    .ok_or_else(|| {
                        Error::NoAdapter(format!(" matching `{w}` (available: {})", if names.is_empty() { "none".into() } else { names.join(", ") }))
                    })?
            }
            None => {
                let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
                    wgpu::DeviceType::DiscreteGpu => 0,
                    wgpu::DeviceType::IntegratedGpu => 1,
                    wgpu::DeviceType::VirtualGpu => 2,
                    wgpu::DeviceType::Other => 3,
                    wgpu::DeviceType::Cpu => 4,
                };
                let mut v = adapters;
                v.sort_by_key(rank);
                v.into_iter().next().ok_or_else(|| Error::NoAdapter(String::new()))?
            }
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let features = adapter.features();
        let has_f16 = features.contains(wgpu::Features::SHADER_F16);
        // Storage buffers that are also mappable live in host-visible memory: only CPU devices,
        // where all memory is, get them.
        let direct_upload = info.device_type == wgpu::DeviceType::Cpu
            && features.contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS)
            && std::env::var("ATTT2M_DIRECT_UPLOAD").map(|v| v != "0").unwrap_or(true);
        let mut wanted = wgpu::Features::SHADER_F16 | wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::SUBGROUP | wgpu::Features::SHADER_INT64;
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
        let checked = std::env::var("ATTT2M_CHECKED").map(|v| v != "0").unwrap_or(false);
        let lanes = fixed_lanes(&info, features);
        let subgroup_ops = features.contains(wgpu::Features::SUBGROUP) && std::env::var("ATTT2M_SUBGROUPS").map(|v| v != "0").unwrap_or(true);
        let int64 = features.contains(wgpu::Features::SHADER_INT64) && std::env::var("ATTT2M_INT64").map(|v| v != "0").unwrap_or(true);
        let wide = lanes != 0 && int64 && std::env::var("ATTT2M_WIDE").map(|v| v != "0").unwrap_or(true);
        let interleave = wide && std::env::var("ATTT2M_INTERLEAVE").map(|v| v != "0").unwrap_or(true);
        let textures = interleave
            && info.device_type == wgpu::DeviceType::Cpu
            && std::env::var("ATTT2M_TEXTURES").map(|v| v != "0").unwrap_or(true);
        let kv_textures = textures && std::env::var("ATTT2M_KV_TEXTURES").map(|v| v != "0").unwrap_or(true);
        let fuse_textures = textures && std::env::var("ATTT2M_FUSE_TEXTURES").map(|v| v != "0").unwrap_or(true);
        let coalesced = match std::env::var("ATTT2M_COALESCED") {
            Ok(v) => v != "0",
            Err(_) => info.device_type != wgpu::DeviceType::Cpu,
        };
        Ok(Gpu {
            device, queue, info, limits, has_f16, checked, lanes, subgroup_ops, int64, wide, interleave, textures, kv_textures, fuse_textures, coalesced, direct_upload,
            pipelines: Mutex::new(HashMap::new()),
            pool: Mutex::new(Vec::new()),
            staging: Mutex::new(Vec::new()),
            prepared: Mutex::new(None),
            texture_upload: Mutex::new(TextureUploads::default()),
            input_textures: Mutex::new([None, None]),
            pass_stats: Mutex::new(PassCacheStats::default()),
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
        let module = if self.checked {
            self.device.create_shader_module(desc)
        } else {
            // SAFETY: every kernel guards its own indices against the sizes in its params, and
            // every launcher asserts that the bound buffers hold those sizes (tests/ops checks
            // each kernel against its reference at edge shapes).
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

    /// Number of pipelines compiled so far.
    pub fn pipeline_count(&self) -> usize {
        self.pipelines.lock().unwrap().len()
    }

    /// Largest storage binding the device accepts, in bytes.
    pub fn max_binding(&self) -> u64 {
        self.limits.max_storage_buffer_binding_size as u64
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
            let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: usage | wgpu::BufferUsages::MAP_WRITE,
                mapped_at_creation: true,
            });
            {
                // Mapped at creation, the buffer reads as zeros until written.
                let mut view =
                    buf.slice(..).get_mapped_range_mut().map_err(|e| Error::Gpu(format!("`{label}`: mapping at creation: {e:?}")))?;
                fill(view.slice(..len as usize));
            }
            buf.unmap();
            return Ok(Arc::new(buf));
        }
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false });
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
        Ok(GpuWeight { store: WeightStore::Buffer(buf), rows, cols, stride, dtype, interleaved: false })
    }

    /// Uploads a `[rows, cols]` weight matrix in the interleaved layout of the 32-byte-word
    /// kernels (see [`GpuWeight::interleaved`]); `cols` must be a multiple of 32.
    pub fn weight_interleaved(&self, label: &str, data: &[f32], rows: usize, cols: usize, dtype: WeightDType) -> Result<GpuWeight> {
        assert!(cols % 32 == 0, "{label}: the interleaved layout needs a multiple of 32 columns, got {cols}");
        let len = (rows.next_multiple_of(super::weights::INTERLEAVE_ROWS) * cols * dtype.bytes()) as u64;
        let buf = self.filled_buffer(label, len, |out| write_rows(data, rows, cols, cols, dtype, true, out))?;
        Ok(GpuWeight { store: WeightStore::Buffer(buf), rows, cols, stride: cols, dtype, interleaved: true })
    }

    /// [`Gpu::weight_interleaved`] into a texture ([`WeightStore::Texture`]): the bytes are
    /// written into an upload buffer (kept for the next matrix) and copied into the texture on
    /// the device.
    pub fn weight_texture(&self, label: &str, data: &[f32], rows: usize, cols: usize, dtype: WeightDType) -> Result<GpuWeight> {
        assert!(cols % 32 == 0, "{label}: the interleaved layout needs a multiple of 32 columns, got {cols}");
        self.texture_rows(label, data, rows, cols, cols, dtype, true)
    }

    /// [`Gpu::weight`] into a texture, rows padded to a multiple of 16 values (conv weights; the
    /// 32-byte-word conv reads whole 16-value blocks).
    pub fn weight_texture_row_major(&self, label: &str, data: &[f32], rows: usize, cols: usize, dtype: WeightDType) -> Result<GpuWeight> {
        self.texture_rows(label, data, rows, cols, cols.next_multiple_of(super::weights::INTERLEAVE_BLOCK), dtype, false)
    }

    #[allow(clippy::too_many_arguments)]
    fn texture_rows(&self, label: &str, data: &[f32], rows: usize, cols: usize, stride: usize, dtype: WeightDType, interleaved: bool) -> Result<GpuWeight> {
        let stored_rows = if interleaved { rows.next_multiple_of(super::weights::INTERLEAVE_ROWS) } else { rows };
        let len = stored_rows * stride * dtype.bytes();
        let texture = self.rgba32_texture(label, len as u64, wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::COPY_SRC)?;
        let row_bytes = texture.width() as u64 * 16;
        let bytes = row_bytes * texture.height() as u64;
        let mut uploads = self.texture_upload.lock().unwrap();
        let slot = uploads.next;
        uploads.next = 1 - slot;
        let src = match uploads.bufs[slot].take() {
            Some((buf, done)) if buf.size() >= bytes => {
                // Mappable again once that copy has run.
                let (tx, rx) = std::sync::mpsc::channel();
                buf.slice(..bytes).map_async(wgpu::MapMode::Write, move |r| {
                    let _ = tx.send(r);
                });
                self.device
                    .poll(wgpu::PollType::Wait { submission_index: Some(done), timeout: None })
                    .map_err(|e| Error::Gpu(format!("poll: {e}")))?;
                rx.recv()
                    .map_err(|_| Error::Gpu("upload mapping callback dropped".into()))?
                    .map_err(|e| Error::Gpu(format!("`{label}`: mapping the texture upload buffer: {e}")))?;
                buf
            }
            _ => self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("texture upload"),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: true,
            }),
        };
        {
            let mut view = src.slice(..bytes).get_mapped_range_mut().map_err(|e| Error::Gpu(format!("`{label}`: mapping: {e:?}")))?;
            let mut out = view.slice(..);
            // A zero tail pads the last texture row (the buffer holds the previous matrix).
            out.slice(len..).fill(0);
            write_rows(data, rows, cols, stride, dtype, interleaved, out.into_slice(..len));
        }
        src.unmap();
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        enc.copy_buffer_to_texture(
            wgpu::TexelCopyBufferInfo {
                buffer: &src,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row_bytes as u32), rows_per_image: Some(texture.height()) },
            },
            texture.as_image_copy(),
            texture.size(),
        );
        let done = self.queue.submit([enc.finish()]);
        uploads.bufs[slot] = Some((src, done));
        let view = Arc::new(texture.create_view(&wgpu::TextureViewDescriptor::default()));
        Ok(GpuWeight { store: WeightStore::Texture { texture: Arc::new(texture), view, bytes }, rows, cols, stride, dtype, interleaved })
    }

    /// A texture of at least `bytes` (16-byte `rgba32uint` texels, [`super::weights::texture_row`]
    /// to a row) that the matmuls and convs on texture weights copy their input rows into and read
    /// them from ([`super::BufRef::InputTexture`]); two per device (`which`), grown when a pass
    /// needs more. They take turns with them within a pass (wgpu orders each write after the
    /// previous reads).
    pub(crate) fn input_texture(&self, which: usize, bytes: u64) -> Result<Arc<wgpu::TextureView>> {
        let mut textures = self.input_textures.lock().unwrap();
        let cur = &mut textures[which];
        if let Some((view, have)) = cur.as_ref() {
            if *have >= bytes {
                return Ok(view.clone());
            }
        }
        let texture = self.rgba32_texture("matmul and conv input (use a smaller batch)", bytes, wgpu::TextureUsages::STORAGE_BINDING)?;
        let view = Arc::new(texture.create_view(&wgpu::TextureViewDescriptor::default()));
        *cur = Some((view.clone(), texture.width() as u64 * 16 * texture.height() as u64));
        Ok(view)
    }

    /// A persistent `rgba32uint` texture of at least `floats` f32s (their bits, 4 to a texel, in
    /// order), zero-filled by wgpu before first use: a KV cache that the attention kernels read as
    /// a read-only storage texture and [`crate::ops::copy::copy_strided`] writes. Returns the view
    /// and its bytes.
    pub fn state_texture(&self, label: &str, floats: usize) -> Result<(Arc<wgpu::TextureView>, u64)> {
        let texture = self.rgba32_texture(label, floats as u64 * 4, wgpu::TextureUsages::STORAGE_BINDING)?;
        let bytes = texture.width() as u64 * 16 * texture.height() as u64;
        Ok((Arc::new(texture.create_view(&wgpu::TextureViewDescriptor::default())), bytes))
    }

    /// An `rgba32uint` texture of whole [`super::weights::texture_row`]-texel rows holding at
    /// least `bytes`, or an error naming `what` where the adapter allows too few rows.
    fn rgba32_texture(&self, what: &str, bytes: u64, usage: wgpu::TextureUsages) -> Result<wgpu::Texture> {
        let width = super::weights::texture_row() as u32;
        let height = super::weights::texture_rows_for(bytes);
        if height > self.limits.max_texture_dimension_2d as u64 {
            return Err(Error::Gpu(format!(
                "`{what}` needs a {width}x{height} texture for {bytes} bytes; this adapter allows {} rows (max_texture_dimension_2d)",
                self.limits.max_texture_dimension_2d
            )));
        }
        Ok(self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(what),
            size: wgpu::Extent3d { width, height: height as u32, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Uint,
            usage,
            view_formats: &[],
        }))
    }

    /// A pooled buffer of at least `size` bytes for intermediates (returned by [`Gpu::recycle`]).
    pub(crate) fn take_buffer(&self, size: u64) -> Result<Arc<wgpu::Buffer>> {
        let size = size.max(16).next_multiple_of(256);
        if size > self.max_binding() {
            return Err(Error::Gpu(format!(
                "an intermediate of {size} bytes exceeds this adapter's max storage binding ({} bytes); use a smaller batch",
                self.max_binding()
            )));
        }
        if let Some(b) = take_pooled(&self.pool, size) {
            return Ok(b);
        }
        Ok(Arc::new(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("intermediate"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })))
    }

    /// A mappable readback buffer of at least `size` bytes, from the staging pool.
    pub(crate) fn take_staging(&self, size: u64) -> Arc<wgpu::Buffer> {
        let size = size.max(4).next_multiple_of(4);
        if let Some(b) = take_pooled(&self.staging, size) {
            return b;
        }
        Arc::new(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }))
    }

    /// Gives an unmapped readback buffer back to the staging pool (a few are kept).
    pub(crate) fn give_staging(&self, buf: Arc<wgpu::Buffer>) {
        give_pooled(&self.staging, [buf], 4);
    }

    /// Gives intermediate buffers back to the pool.
    pub(crate) fn recycle(&self, bufs: impl IntoIterator<Item = Arc<wgpu::Buffer>>) {
        give_pooled(&self.pool, bufs, 64);
    }

    /// Drops every pooled intermediate buffer and the cached device objects of the last pass
    /// (which also hold on to the persistent buffers that pass bound).
    pub fn trim(&self) {
        self.forget_cached_pass();
        self.pool.lock().unwrap().clear();
        self.staging.lock().unwrap().clear();
    }

    /// Takes the last pass's device objects out of the cache (another thread's pass meanwhile
    /// prepares its own).
    pub(crate) fn take_prepared(&self) -> Option<Prepared> {
        // Uploads are over once passes run.
        *self.texture_upload.lock().unwrap() = TextureUploads::default();
        self.prepared.lock().unwrap().take()
    }

    /// Caches a pass's device objects for the next pass; a pass cached meanwhile by another
    /// thread gives its intermediates back to the pool.
    pub(crate) fn keep_prepared(&self, p: Prepared) {
        let old = self.prepared.lock().unwrap().replace(p);
        self.retire(old);
    }

    /// Gives a no longer cached pass's intermediates back to the pool; the rest is dropped.
    pub(crate) fn retire(&self, old: Option<Prepared>) {
        if let Some(old) = old {
            self.recycle(old.slots);
        }
    }

    /// Drops the cached device objects of the last pass (its intermediates go back to the pool).
    pub fn forget_cached_pass(&self) {
        self.retire(self.take_prepared());
    }

    /// Whether the last pass's device objects are cached (and with them the buffers it bound).
    pub fn has_cached_pass(&self) -> bool {
        self.prepared.lock().unwrap().is_some()
    }

    pub(crate) fn count_pass(&self, reused: bool) {
        let mut s = self.pass_stats.lock().unwrap();
        if reused {
            s.reused += 1;
        } else {
            s.prepared += 1;
        }
    }

    /// How many passes reused the previous pass's device objects, and how many prepared their own.
    pub fn pass_cache_stats(&self) -> PassCacheStats {
        *self.pass_stats.lock().unwrap()
    }

    /// Waits until the queue is idle, pending buffer writes (weight uploads) included.
    pub fn wait(&self) -> Result<()> {
        self.queue.submit([]);
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| Error::Gpu(format!("poll: {e}")))
    }
}

/// The subgroup width of [`Gpu::lanes`]: the adapter's, where it is fixed at a width the subgroup
/// kernels are built for and divides the workgroup size; else 0.
fn fixed_lanes(info: &wgpu::AdapterInfo, features: wgpu::Features) -> u32 {
    let (min, max) = (info.subgroup_min_size, info.subgroup_max_size);
    let on = features.contains(wgpu::Features::SUBGROUP) && std::env::var("ATTT2M_SUBGROUPS").map(|v| v != "0").unwrap_or(true);
    if on && min == max && crate::gpu::shaders::LANE_WIDTHS.contains(&min) && super::WG % min == 0 {
        min
    } else {
        0
    }
}

/// The smallest pooled buffer of `size` to `2 * size` bytes, taken out of `pool`.
fn take_pooled(pool: &Mutex<Vec<Arc<wgpu::Buffer>>>, size: u64) -> Option<Arc<wgpu::Buffer>> {
    let mut pool = pool.lock().unwrap();
    let best = pool
        .iter()
        .enumerate()
        .filter(|(_, b)| b.size() >= size && b.size() <= size * 2)
        .min_by_key(|(_, b)| b.size())
        .map(|(i, _)| i)?;
    Some(pool.swap_remove(best))
}

/// Puts buffers back into `pool`, keeping at most `cap` (the oldest go first) so that a one-off
/// large pass does not pin memory forever.
fn give_pooled(pool: &Mutex<Vec<Arc<wgpu::Buffer>>>, bufs: impl IntoIterator<Item = Arc<wgpu::Buffer>>, cap: usize) {
    let mut pool = pool.lock().unwrap();
    pool.extend(bufs);
    let excess = pool.len().saturating_sub(cap);
    pool.drain(..excess);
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
                let WeightStore::Texture { texture, bytes: tex_bytes, .. } = &t.store else { panic!("a texture weight") };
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
