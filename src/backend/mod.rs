//! The operator set the model code is written against, implemented twice: [`CpuBackend`] runs
//! the scalar references eagerly, [`GpuBackend`] records WGSL dispatches into a planned graph and
//! runs it at [`Backend::fetch`]. The same model code therefore drives both paths, and the CPU
//! path is the reference the GPU path is judged by.

mod cpu;
mod gpu;

pub use cpu::CpuBackend;
pub use gpu::GpuBackend;

use crate::ops::{AttnSpec, ConvOpts, ConvSpec, LinearOpts, SampleSpec, Strides};
use crate::{Result, Tensor};

/// A strided view of an activation tensor.
pub type View<'a, T> = (&'a T, Strides);

/// Contiguous `[batch, rows, cols]` strides starting at `offset`.
pub fn strides(offset: usize, row_stride: usize, batch_stride: usize) -> Strides {
    Strides { offset, row_stride, batch_stride }
}

/// A read of sampled ids that may still be running on the device ([`Backend::begin_read_ids`]).
#[derive(Debug)]
pub enum IdsRead {
    /// Already read (backends that run eagerly).
    Ready(Vec<u32>),
    /// The `n`-th pass submitted by [`Backend::begin_read_ids`]; its readback is pending.
    Pending(u64),
}

/// The engine's operator set.
pub trait Backend {
    /// An activation tensor (f32) or id tensor (u32 on the device).
    type T: Clone;
    /// A weight matrix in the backend's layout.
    type W;

    /// A new backend on the same device with the same settings (kernel choices, storage types)
    /// and nothing recorded: another context for the weights uploaded through this one.
    fn fork(&self) -> Self
    where
        Self: Sized;

    /// Human-readable description of the device.
    fn describe(&self) -> String;

    /// A `[n, k]` matrix (linear weight, embedding table).
    fn matrix(&mut self, label: &str, t: &Tensor) -> Result<Self::W>;
    /// A `[cout, cin, k]` convolution weight.
    fn conv_weight(&mut self, label: &str, t: &Tensor) -> Result<Self::W>;
    /// A `[codes, dim]` codebook, always kept in f32.
    fn codebook(&mut self, label: &str, t: &Tensor) -> Result<Self::W>;
    /// A persistent f32 tensor (bias, norm parameters, tables, masks).
    fn constant(&mut self, label: &str, t: &Tensor) -> Result<Self::T>;
    /// A persistent zero tensor that survives [`Backend::fetch`] (KV caches).
    fn state(&mut self, label: &str, shape: &[usize]) -> Result<Self::T>;
    /// A `[batch, rows, 2 * heads * head_dim]` K|V state (a self-attention KV cache, the words'
    /// K/V of a cross-attention): a [`Backend::state`] that only [`Backend::linear_split`],
    /// [`Backend::copy_into`] and [`Backend::attention`] touch, so a backend may keep it where
    /// attention reads fastest.
    fn kv_cache(&mut self, label: &str, shape: &[usize], head_dim: usize) -> Result<Self::T> {
        let _ = head_dim;
        self.state(label, shape)
    }

    /// A per-pass input.
    fn input(&mut self, t: &Tensor) -> Self::T;
    /// A per-pass id input.
    fn input_ids(&mut self, ids: &[u32]) -> Self::T;
    /// Shape of a tensor.
    fn shape(&self, t: &Self::T) -> Vec<usize>;
    /// The same elements under another shape.
    fn reshape(&mut self, t: &Self::T, shape: &[usize]) -> Self::T;

    /// `act(x W^T + b) (+ residual)` over the last dimension.
    fn linear(&mut self, x: &Self::T, w: &Self::W, b: Option<&Self::T>, opts: LinearOpts, residual: Option<&Self::T>) -> Self::T;
    /// [`Backend::linear`] of `x` `[batch, rows, k]` whose output columns `split..` go straight
    /// into `dst` at `at` (row i of batch entry b at `at.offset + b * at.batch_stride + i *
    /// at.row_stride`): the K|V part of a fused Q|K|V projection, written into the KV cache.
    /// Returns the first `split` columns, `[batch, rows, split]`.
    #[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
    fn linear_split(&mut self, x: &Self::T, w: &Self::W, b: Option<&Self::T>, opts: LinearOpts, split: usize, dst: &Self::T, at: Strides) -> Self::T {
        let sh = self.shape(x);
        let (batch, rows) = (sh[0], sh[1]);
        let y = self.linear(x, w, b, opts, None);
        let n = *self.shape(&y).last().unwrap();
        self.copy_into(&y, strides(split, n, rows * n), dst, at, batch, rows, n - split);
        self.select(&y, strides(0, n, rows * n), batch, rows, split)
    }
    /// 1-D convolution of `[batch, t, cin]`.
    fn conv1d(&mut self, x: &Self::T, w: &Self::W, b: &Self::T, spec: ConvSpec, opts: ConvOpts, residual: Option<&Self::T>) -> Self::T;
    /// LayerNorm over the last dimension.
    fn layernorm(&mut self, x: &Self::T, gamma: &Self::T, beta: &Self::T, eps: f32) -> Self::T;
    /// Elementwise activation.
    fn activation(&mut self, x: &Self::T, act: crate::ops::Act) -> Self::T;
    /// Softmax over the last dimension.
    fn softmax(&mut self, x: &Self::T) -> Self::T;
    /// One step of a GRU direction over packed sequences (see [`crate::ops::gru::gru_cell`]):
    /// `gi` `[batch, t, 3h]` input projections of every step, `gh` `[batch, 3h]` this step's
    /// hidden projection, `h` `[batch, h]`, `lens` `[batch]` ids (each at most `t`); returns the
    /// next `[batch, h]` state.
    #[allow(clippy::too_many_arguments)] // an op's operands and spec, as its kernel takes them
    fn gru_cell(&mut self, gi: &Self::T, gh: &Self::T, h: &Self::T, lens: &Self::T, step: usize, reverse: bool) -> Self::T;
    /// Multi-head attention, output `[batch, q_len, heads * head_dim]`.
    fn attention(&mut self, q: View<Self::T>, k: View<Self::T>, v: View<Self::T>, spec: &AttnSpec, mask: Option<&Self::T>) -> Self::T;
    /// Attention weights `[batch, heads, q_len, kv_len]`.
    fn attention_weights(&mut self, q: View<Self::T>, k: View<Self::T>, spec: &AttnSpec, mask: Option<&Self::T>) -> Self::T;
    /// `alpha a + beta b`, `b` broadcast over leading dimensions.
    fn axpby(&mut self, a: &Self::T, b: &Self::T, alpha: f32, beta: f32) -> Self::T;
    /// Index gather (see [`crate::reference::gather`]).
    fn gather(&mut self, sources: &[&Self::T], map: &[u32], shape: &[usize]) -> Self::T;
    /// Rows `ids[offset..offset + rows]` of an embedding table.
    fn embedding(&mut self, table: &Self::W, ids: &Self::T, offset: usize, rows: usize) -> Self::T;
    /// Nearest upsampling in time of `[batch, t, c]`.
    fn upsample(&mut self, x: &Self::T, factor: usize) -> Self::T;
    /// Nearest codebook id for each row.
    fn nearest_code(&mut self, x: &Self::T, codebook: &Self::W) -> Self::T;
    /// One sampled id per logits row (rows at `offset + r * stride`).
    fn sample(&mut self, logits: &Self::T, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec) -> Self::T;
    /// [`Backend::sample`] into the persistent `[rows]` id tensor `dst` (a state), which a later
    /// pass can embed without the ids visiting the host (pipelined decoding).
    #[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
    fn sample_into(&mut self, logits: &Self::T, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec, dst: &Self::T) {
        let ids = self.sample(logits, rows, vocab, offset, stride, spec);
        self.copy_into(&ids, strides(0, rows, rows), dst, strides(0, rows, rows), 1, 1, rows);
    }
    /// Copies a strided block into `dst` in place.
    #[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
    fn copy_into(&mut self, src: &Self::T, ss: Strides, dst: &Self::T, ds: Strides, batch: usize, rows: usize, cols: usize);
    /// A new `[batch, rows, cols]` tensor from a strided block of `src`.
    fn select(&mut self, src: &Self::T, ss: Strides, batch: usize, rows: usize, cols: usize) -> Self::T;

    /// Runs everything recorded and reads back `f32s` and `ids` in one transfer. Per-pass
    /// tensors are invalid afterwards; constants and states persist.
    fn fetch(&mut self, f32s: &[&Self::T], ids: &[&Self::T]) -> Result<(Vec<Tensor>, Vec<Vec<u32>>)>;

    /// [`Backend::fetch`] for f32 tensors only.
    fn read(&mut self, ts: &[&Self::T]) -> Result<Vec<Tensor>> {
        Ok(self.fetch(ts, &[])?.0)
    }
    /// [`Backend::fetch`] for one id tensor.
    fn read_ids(&mut self, t: &Self::T) -> Result<Vec<u32>> {
        Ok(self.fetch(&[], &[t])?.1.remove(0))
    }
    /// Starts everything recorded and a read of the id tensor `t` without waiting for it: the
    /// next pass can be recorded and submitted while this one runs. [`Backend::finish_read_ids`]
    /// gives the ids; finishing a read drops any older read not finished.
    fn begin_read_ids(&mut self, t: &Self::T) -> Result<IdsRead> {
        Ok(IdsRead::Ready(self.read_ids(t)?))
    }
    /// Waits for a read begun by [`Backend::begin_read_ids`].
    fn finish_read_ids(&mut self, read: IdsRead) -> Result<Vec<u32>> {
        match read {
            IdsRead::Ready(ids) => Ok(ids),
            IdsRead::Pending(n) => Err(crate::Error::invalid(format!("pass {n} was not begun by this backend"))),
        }
    }
    /// Whether generation should keep the next decode step in flight while the host reads the
    /// last one's ids (see `model::sampler::generate`). False for backends that run eagerly.
    fn pipelines_decode(&self) -> bool {
        false
    }

    /// What bounds the rows of one batch on this backend: the memory it can still give and its
    /// largest single buffer, each where known (None: unbounded, e.g. the CPU reference).
    fn memory_bounds(&self) -> MemoryBounds {
        MemoryBounds::default()
    }
}

/// See [`Backend::memory_bounds`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryBounds {
    /// Bytes the device can still allocate.
    pub available: Option<u64>,
    /// Bytes of the largest buffer one binding may hold.
    pub max_binding: Option<u64>,
}
