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

/// A `[rows, cols]` weight matrix on the device, each row padded to `stride` (a multiple of 4).
#[derive(Clone, Debug)]
pub struct GpuWeight {
    /// Device buffer.
    pub buf: Arc<wgpu::Buffer>,
    /// Output features (PyTorch's `out_features`).
    pub rows: usize,
    /// Input features as the kernel sees them (conv: `k * cin_padded`).
    pub cols: usize,
    /// Padded row length in elements.
    pub stride: usize,
    /// Storage type.
    pub dtype: WeightDType,
}

impl GpuWeight {
    /// Bytes on the device.
    pub fn bytes(&self) -> u64 {
        self.buf.size()
    }
}

/// Pads each of `rows` rows of `cols` values to `stride` and encodes them for the device into
/// `out` (`rows * stride` values), one row at a time through a small scratch row.
pub fn write_rows(data: &[f32], rows: usize, cols: usize, stride: usize, dtype: WeightDType, mut out: wgpu::WriteOnly<'_, [u8]>) {
    assert!(stride >= cols && stride % 4 == 0);
    assert_eq!(data.len(), rows * cols);
    let row_bytes = stride * dtype.bytes();
    assert_eq!(out.len(), rows * row_bytes);
    // Row scratch, padding included (zero); `half`'s slice conversion uses F16C where present.
    let mut f32_row = vec![0f32; stride];
    let mut f16_row = vec![half::f16::ZERO; stride];
    for r in 0..rows {
        let src = &data[r * cols..(r + 1) * cols];
        let bytes: &[u8] = match dtype {
            WeightDType::F32 => {
                f32_row[..cols].copy_from_slice(src);
                bytemuck::cast_slice(&f32_row)
            }
            WeightDType::F16 => {
                use half::slice::HalfFloatSliceExt;
                f16_row[..cols].convert_from_f32_slice(src);
                bytemuck::cast_slice(&f16_row)
            }
        };
        out.slice(r * row_bytes..(r + 1) * row_bytes).copy_from_slice(bytes);
    }
}
