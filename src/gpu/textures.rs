//! Textures on the device: weight matrices (uploaded through two alternating buffers), the
//! matmuls' and convs' input textures, and KV caches, all `rgba32uint` with whole rows of
//! [`super::weights::texture_row`] texels.

use super::weights::{write_rows, GpuWeight, WeightDType, WeightMemory};
use super::Gpu;
use crate::error::{Error, Result};
use std::sync::Arc;

/// A texture view and its size in bytes.
pub(super) type SizedView = (Arc<wgpu::TextureView>, u64);

/// Two upload buffers used in turn, so that one matrix is written while the previous one is
/// copied into its texture: reused (their memory is touched once, not once per matrix), each with
/// the submission of its last copy.
#[derive(Default)]
pub(super) struct TextureUploads {
    pub(super) bufs: [Option<(wgpu::Buffer, wgpu::SubmissionIndex)>; 2],
    /// The one whose copy was submitted longer ago.
    pub(super) next: usize,
}

impl Gpu {
    /// [`Gpu::weight_interleaved`] into a texture ([`WeightMemory::Texture`]): the bytes are
    /// written into an upload buffer (kept for the next matrix) and copied into the texture on
    /// the device.
    pub fn weight_texture(&self, label: &str, data: &[f32], rows: usize, cols: usize, dtype: WeightDType) -> Result<GpuWeight> {
        assert!(cols.is_multiple_of(32), "{label}: the interleaved layout needs a multiple of 32 columns, got {cols}");
        self.texture_rows(label, data, rows, cols, cols, dtype, true)
    }

    /// [`Gpu::weight`] into a texture, rows padded to a multiple of 16 values (conv weights; the
    /// 32-byte-word conv reads whole 16-value blocks).
    pub fn weight_texture_row_major(&self, label: &str, data: &[f32], rows: usize, cols: usize, dtype: WeightDType) -> Result<GpuWeight> {
        self.texture_rows(label, data, rows, cols, cols.next_multiple_of(super::weights::INTERLEAVE_BLOCK), dtype, false)
    }

    #[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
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
                    .map_err(|e| self.poll_error(e))?;
                rx.recv()
                    .map_err(|_| Error::Gpu("upload mapping callback dropped".into()))?
                    .map_err(|e| Error::Gpu(format!("`{label}`: mapping the texture upload buffer: {e}")))?;
                buf
            }
            _ => self.allocate("a texture upload buffer", bytes, || {
                self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("texture upload"),
                    size: bytes,
                    usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: true,
                })
            })?,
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
        Ok(GpuWeight { store: WeightMemory::Texture { texture: Arc::new(texture), view, bytes }, rows, cols, stride, dtype, interleaved })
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
        let texture = self.rgba32_texture("matmul and conv input (run fewer sequences at once: generate --batch-size)", bytes, wgpu::TextureUsages::STORAGE_BINDING)?;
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
        let texel_bytes = width as u64 * 16 * height;
        self.allocate(what, texel_bytes, || self.device.create_texture(&wgpu::TextureDescriptor {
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
}
