//! `QuantizeEMAReset` at inference (spec §2.3): nearest code by `‖x − c‖²`, first index on ties;
//! dequantisation is a codebook row lookup.

use super::config::{Names, VqConfig};
use crate::backend::Backend;
use crate::Result;

/// The codebook, kept in f32 on every backend so codes are exact.
pub struct Quantizer<B: Backend> {
    /// `[nb_code, code_dim]`.
    pub codebook: B::W,
    /// Codes.
    pub nb_code: usize,
    /// Code dimension.
    pub code_dim: usize,
}

impl<B: Backend> Quantizer<B> {
    /// Loads `quantizer.codebook`.
    pub fn load(b: &mut B, n: &Names, cfg: &VqConfig) -> Result<Self> {
        let cb = n.tensor("quantizer.codebook", &[cfg.nb_code, cfg.code_dim])?;
        Ok(Quantizer { codebook: b.codebook(&n.full("quantizer.codebook"), &cb)?, nb_code: cfg.nb_code, code_dim: cfg.code_dim })
    }

    /// One id per `code_dim` row of `x`.
    pub fn quantize(&self, b: &mut B, x: &B::T) -> B::T {
        b.nearest_code(x, &self.codebook)
    }

    /// Rows `ids[offset .. offset + rows]` of the codebook, `[rows, code_dim]`.
    pub fn dequantize(&self, b: &mut B, ids: &B::T, offset: usize, rows: usize) -> B::T {
        b.embedding(&self.codebook, ids, offset, rows)
    }
}
