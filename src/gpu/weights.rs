//! Weight matrices on the device: rows padded to a multiple of 4 so kernels load aligned vec4s,
//! stored as f32 or as f16 pairs packed in u32 (portable: `unpack2x16float` needs no feature).

use std::sync::Arc;

/// Element type of a weight buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WeightDType {
    /// 4 bytes per value.
    F32,
    /// 2 bytes per value, packed two per u32.
    F16,
}

impl WeightDType {
    /// Bytes per stored value.
    pub fn bytes(self) -> usize {
        match self {
            WeightDType::F32 => 4,
            WeightDType::F16 => 2,
        }
    }
}

/// Rows per group of the interleaved layout (8 `gemv_wide` lanes x 8 columns; a subgroup of any width streams whole or half groups).
pub const INTERLEAVE_ROWS: usize = 64;
/// Values per interleaved block (one 32-byte f16 word, two f32 words).
pub const INTERLEAVE_BLOCK: usize = 16;

/// A `[rows, cols]` weight matrix on the device, each row padded to `stride` (a multiple of 4).
#[derive(Clone, Debug)]
pub struct GpuWeight {
    /// Where the values are.
    pub store: WeightMemory,
    /// Output features (PyTorch's `out_features`).
    pub rows: usize,
    /// Input features as the kernel sees them (conv: `k * cin_padded`).
    pub cols: usize,
    /// Padded row length in elements.
    pub stride: usize,
    /// Storage type.
    pub dtype: WeightDType,
    /// Row-major (false), or interleaved for CPU devices (true): rows in groups of
    /// [`INTERLEAVE_ROWS`] (the last one zero-padded), and within a group the 16-value blocks
    /// ordered `[block][row % 8][(row / 8) % 8]`, so that the 64 rows a `gemv_wide` subgroup
    /// streams are one contiguous stream (see [`interleaved_block`]). Needs `cols % 32 == 0`;
    /// only the 32-byte-word kernels and the embedding lookup read it.
    pub interleaved: bool,
}

/// Device memory holding a weight matrix.
#[derive(Clone, Debug)]
pub enum WeightMemory {
    /// A storage buffer.
    Buffer(Arc<wgpu::Buffer>),
    /// An `rgba32uint` texture holding the buffer's bytes in order, [`texture_row`] 16-byte
    /// texels to a texture row (the last row zero-padded): on CPU devices (llvmpipe) texel
    /// fetches stream 2-4x faster than storage loads. Interleaved matrices and row-major conv
    /// weights whose rows are whole 16-value blocks, read only by the 32-byte-word kernels
    /// (`W_TEX`); `bytes` is the texture's size.
    Texture { texture: Arc<wgpu::Texture>, view: Arc<wgpu::TextureView>, bytes: u64 },
}

/// Texels per row of a weight texture (`W_TEX_ROW` in `shaders/common.wgsl`).
pub fn texture_row() -> usize {
    crate::gpu::shaders::const_u32("common", "W_TEX_ROW") as usize
}

/// Texture rows (of [`texture_row`] 16-byte texels) that hold `bytes`.
pub fn texture_rows_for(bytes: u64) -> u64 {
    bytes.div_ceil(texture_row() as u64 * 16)
}

/// Index of 16-value block `block` of `row` in an interleaved matrix of `stride` values per row.
pub fn interleaved_block(row: usize, block: usize, stride: usize) -> usize {
    let blocks = stride / INTERLEAVE_BLOCK;
    ((row / INTERLEAVE_ROWS) * blocks + block) * INTERLEAVE_ROWS + (row % 8) * 8 + (row / 8) % 8
}

impl GpuWeight {
    /// Bytes on the device.
    pub fn bytes(&self) -> u64 {
        match &self.store {
            WeightMemory::Buffer(b) => b.size(),
            WeightMemory::Texture { bytes, .. } => *bytes,
        }
    }

    /// Whether the matrix is in a texture.
    pub fn is_texture(&self) -> bool {
        matches!(self.store, WeightMemory::Texture { .. })
    }

    /// The storage buffer, for the kernels that read nothing else (the codebook search).
    pub fn buffer(&self, what: &str) -> &Arc<wgpu::Buffer> {
        match &self.store {
            WeightMemory::Buffer(b) => b,
            WeightMemory::Texture { .. } => panic!("{what} reads its weights from a storage buffer, not a texture"),
        }
    }

    /// The binding of the kernels that read a buffer or a texture (linear, conv1d, embedding).
    pub fn binding(&self) -> crate::gpu::BufRef {
        match &self.store {
            WeightMemory::Buffer(b) => crate::gpu::BufRef::Fixed(b.clone()),
            WeightMemory::Texture { view, bytes, .. } => crate::gpu::BufRef::Texture(view.clone(), *bytes),
        }
    }
}

/// Pads each of `rows` rows of `cols` values to `stride` and encodes them for the device into
/// `out` (`rows * stride` values), one row at a time through a small scratch row. With
/// `interleaved`, `out` holds whole groups of [`INTERLEAVE_ROWS`] rows (padding rows zero), each
/// assembled in a scratch group with its rows' blocks at their interleaved places and written out
/// in one piece.
pub fn write_rows(data: &[f32], rows: usize, cols: usize, stride: usize, dtype: WeightDType, interleaved: bool, mut out: wgpu::WriteOnly<'_, [u8]>) {
    assert!(stride >= cols && stride.is_multiple_of(4));
    assert_eq!(data.len(), rows * cols);
    let row_bytes = stride * dtype.bytes();
    let stored_rows = if interleaved { rows.next_multiple_of(INTERLEAVE_ROWS) } else { rows };
    assert!(!interleaved || stride.is_multiple_of(INTERLEAVE_BLOCK));
    assert_eq!(out.len(), stored_rows * row_bytes);
    let block_bytes = INTERLEAVE_BLOCK * dtype.bytes();
    let group_bytes = INTERLEAVE_ROWS * row_bytes;
    let mut group = if interleaved { vec![0u8; group_bytes] } else { Vec::new() };
    // Row scratch, padding included (zero); `half`'s slice conversion uses F16C where present.
    let mut f32_row = vec![0f32; stride];
    let mut f16_row = vec![half::f16::ZERO; stride];
    for r in 0..stored_rows {
        let bytes: &[u8] = if r >= rows {
            // Padding rows of the last interleaved group: zero (staging memory is not).
            f32_row.fill(0.0);
            &bytemuck::cast_slice(&f32_row)[..row_bytes]
        } else {
            let src = &data[r * cols..(r + 1) * cols];
            match dtype {
                WeightDType::F32 => {
                    f32_row[..cols].copy_from_slice(src);
                    bytemuck::cast_slice(&f32_row)
                }
                WeightDType::F16 => {
                    use half::slice::HalfFloatSliceExt;
                    f16_row[..cols].convert_from_f32_slice(src);
                    bytemuck::cast_slice(&f16_row)
                }
            }
        };
        if !interleaved {
            out.slice(r * row_bytes..(r + 1) * row_bytes).copy_from_slice(bytes);
            continue;
        }
        let g0 = (r / INTERLEAVE_ROWS) * INTERLEAVE_ROWS;
        for (b, block) in bytes.chunks_exact(block_bytes).enumerate() {
            let at = interleaved_block(r - g0, b, stride) * block_bytes;
            group[at..at + block_bytes].copy_from_slice(block);
        }
        if r + 1 - g0 == INTERLEAVE_ROWS {
            out.slice(g0 * row_bytes..g0 * row_bytes + group_bytes).copy_from_slice(&group);
        }
    }
}
