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

/// Pads each of `rows` rows of `cols` values to `stride` and encodes them for the device.
pub fn pack_rows(data: &[f32], rows: usize, cols: usize, stride: usize, dtype: WeightDType) -> Vec<u8> {
    assert!(stride >= cols && stride % 4 == 0);
    assert_eq!(data.len(), rows * cols);
    match dtype {
        WeightDType::F32 => {
            let mut out = vec![0f32; rows * stride];
            for r in 0..rows {
                out[r * stride..r * stride + cols].copy_from_slice(&data[r * cols..(r + 1) * cols]);
            }
            bytemuck::cast_slice(&out).to_vec()
        }
        WeightDType::F16 => {
            let mut out = vec![half::f16::ZERO; rows * stride];
            for r in 0..rows {
                for c in 0..cols {
                    out[r * stride + c] = half::f16::from_f32(data[r * cols + c]);
                }
            }
            bytemuck::cast_slice(&out).to_vec()
        }
    }
}
