//! The WGSL backend: ops record dispatches into a [`Graph`]; [`Backend::fetch`] plans, runs and
//! reads back once.

use super::{Backend, View};
use crate::gpu::{BufRef, GTensor, Gpu, GpuWeight, Graph, KernelFamily, WeightDType};
use crate::ops::{self, Act, AttnSpec, ConvOpts, ConvSpec, LinearOpts, SampleSpec, Strides};
use crate::{Error, Result, Tensor};
use std::sync::Arc;

/// Records onto the device `gpu`, storing matrices as `dtype`.
pub struct GpuBackend {
    /// The device.
    pub gpu: Arc<Gpu>,
    /// Storage type for matrix and conv weights (codebooks stay f32).
    pub dtype: WeightDType,
    graph: Graph,
    generation: u64,
    /// Bytes of weights and states uploaded through this backend.
    pub persistent_bytes: u64,
    /// Peak intermediate bytes of the largest pass run so far (from the buffer plan, plus the
    /// input textures of the matmuls and convs on texture weights).
    pub peak_intermediate_bytes: u64,
    /// Dispatches in the last pass.
    pub last_dispatches: usize,
    /// Whether generation keeps one decode step in flight ([`Backend::pipelines_decode`]): on by
    /// default where [`Gpu::coalesced`] (GPUs, whose steps are short enough for the host's
    /// round trip to matter), off on CPU devices. `ATTT2M_PIPELINE=0/1` overrides.
    pub pipelined: bool,
    /// Whether later [`Backend::matrix`] uploads use the interleaved layout where they can (see
    /// [`Gpu::interleave`]; also needs the graph's wide loads).
    pub interleave: bool,
    /// Whether those interleaved uploads, and conv weights with whole 16-channel blocks, go into
    /// textures (see [`Gpu::textures`]).
    pub textures: bool,
    /// Whether passes are rewritten so that kernels feeding a matmul write its input texture
    /// (see [`Gpu::fuse_textures`]).
    pub fuse_textures: bool,
    /// Passes begun by `begin_read_ids`, oldest first, and the number of the next.
    in_flight: std::collections::VecDeque<(u64, crate::gpu::pass::Submitted)>,
    next_read: u64,
}

/// A device tensor tagged with the pass it belongs to (persistent tensors have no pass).
#[derive(Clone, Debug)]
pub struct GpuTensor {
    t: GTensor,
    generation: Option<u64>,
}

impl GpuBackend {
    /// A backend on `gpu` running the kernels [`crate::gpu::tuned::choices_for`] picks (the tune
    /// cache's, else the adapter profile's): what opening a model, `generate` and the stage
    /// commands use.
    pub fn tuned(gpu: Arc<Gpu>, dtype: WeightDType) -> crate::Result<Self> {
        let choices = crate::gpu::tuned::choices_for(&gpu, None)?;
        let mut b = GpuBackend::new(gpu, dtype);
        b.use_choices(&choices);
        Ok(b)
    }

    /// A backend on `gpu`.
    pub fn new(gpu: Arc<Gpu>, dtype: WeightDType) -> Self {
        let graph = Graph::for_gpu(&gpu);
        let pipelined = gpu.options.pipeline.unwrap_or(gpu.profile != crate::gpu::AdapterProfile::Cpu);
        let (interleave, textures, fuse_textures) = (gpu.interleave, gpu.textures, gpu.fuse_textures);
        GpuBackend {
            gpu,
            dtype,
            graph,
            generation: 0,
            persistent_bytes: 0,
            peak_intermediate_bytes: 0,
            last_dispatches: 0,
            pipelined,
            interleave,
            textures,
            fuse_textures,
            in_flight: Default::default(),
            next_read: 0,
        }
    }

    /// Picks the kernel family of later passes (to compare or test them; by default the device's
    /// own, see [`Gpu`]). `Subgroup` falls back to the portable kernels where the adapter's
    /// subgroups have no fixed width. The 32-byte-word kernels belong to the subgroup family:
    /// they are on with it where [`Gpu::wide`], off with the others.
    pub fn use_kernel_family(&mut self, family: KernelFamily) {
        let wide = family == KernelFamily::Subgroup && self.gpu.wide;
        let v = crate::gpu::Variant { family, wide, texture: wide && self.gpu.textures };
        self.use_choices(&crate::gpu::Choices::uniform(v, crate::gpu::choice::Why::Forced));
    }

    /// Runs later passes (and stores later uploads) with each operator class's variant from
    /// `choices` (what `gpu` can run of it, [`crate::gpu::Variant::clamp`]).
    pub fn use_choices(&mut self, choices: &crate::gpu::Choices) {
        self.graph.classes = choices.on(&self.gpu);
    }

    /// The variant each operator class runs now.
    pub fn choices(&self) -> [crate::gpu::Variant; 4] {
        self.graph.classes
    }

    /// Turns 64-bit f16 weight loads on or off for later passes (on by default where shaders
    /// have 64-bit integers).
    pub fn use_int64_loads(&mut self, on: bool) {
        self.graph.int64 = on && self.gpu.int64;
        self.graph.words32 = on && self.gpu.words32;
    }

    /// Turns 32-byte weight words on or off for later passes (on by default where [`Gpu::wide`]):
    /// `gemv_wide` for decode GEMVs and `W_WIDE` in the subgroup matmuls; without it the subgroup
    /// family reads f16 weights as 64-bit words.
    pub fn use_wide_loads(&mut self, on: bool) {
        for v in &mut self.graph.classes {
            v.wide = on && self.gpu.wide && v.family == KernelFamily::Subgroup;
            v.texture &= v.wide;
        }
    }

    fn wrap(&self, t: GTensor) -> GpuTensor {
        GpuTensor { generation: Some(self.generation), t }
    }

    fn get<'a>(&self, t: &'a GpuTensor) -> &'a GTensor {
        if let Some(g) = t.generation {
            assert_eq!(g, self.generation, "a per-pass tensor was used after its pass ran");
        }
        &t.t
    }

    /// Submits everything recorded with `outs` as outputs; the recorded tensors become invalid.
    fn start_pass(&mut self, outs: &[GTensor]) -> Result<crate::gpu::pass::Submitted> {
        let refs: Vec<&GTensor> = outs.iter().collect();
        let next = self.graph.empty_like();
        let mut graph = std::mem::replace(&mut self.graph, next);
        self.generation += 1;
        self.rewrite(&mut graph, &refs);
        self.last_dispatches = graph.len();
        // The matmuls' and convs' input textures count as intermediates (whole texture rows).
        let input_texture = crate::gpu::weights::texture_rows_for(graph.input_texture_bytes) * crate::gpu::texture_row() as u64 * 16;
        let input_textures = input_texture * graph.input_textures_used() as u64;
        self.peak_intermediate_bytes = self.peak_intermediate_bytes.max(graph.plan(&refs).peak_bytes() + input_textures);
        graph.submit(&self.gpu, &refs)
    }

    /// The recorded, not yet run, pass as a readable plan (`attt2m plan`).
    pub fn describe_plan(&self, outputs: &[&GpuTensor]) -> String {
        let outs: Vec<&GTensor> = outputs.iter().map(|t| self.get(t)).collect();
        let mut graph = self.graph.clone();
        self.rewrite(&mut graph, &outs);
        graph.describe(&outs)
    }

    /// The rewrites a pass gets before it is planned: kernels that feed a matmul write its input
    /// texture themselves (gpu/fuse.rs).
    fn rewrite(&self, graph: &mut Graph, outputs: &[&GTensor]) {
        if self.fuse_textures {
            graph.fuse_texture_outputs(outputs);
        }
    }

    /// Whether `t` lives in a texture (a KV cache from [`Backend::kv_cache`] on CPU devices).
    pub fn in_texture(&self, t: &GpuTensor) -> bool {
        matches!(t.t.buf, BufRef::Texture(..))
    }

    fn fixed(&mut self, buf: Arc<wgpu::Buffer>, shape: Vec<usize>) -> GpuTensor {
        self.persistent_bytes += buf.size();
        GpuTensor { t: GTensor { buf: BufRef::Fixed(buf), shape }, generation: None }
    }
}

impl Drop for GpuBackend {
    /// The device's cached last pass binds this backend's weights and states: let them go.
    fn drop(&mut self) {
        self.gpu.forget_cached_pass();
    }
}

fn dims2(label: &str, t: &Tensor) -> Result<(usize, usize)> {
    if t.shape.len() != 2 {
        return Err(Error::Shape { name: label.into(), expected: "a 2-D matrix".into(), got: format!("{:?}", t.shape) });
    }
    Ok((t.shape[0], t.shape[1]))
}

impl Backend for GpuBackend {
    type T = GpuTensor;
    type W = GpuWeight;

    fn fork(&self) -> Self {
        let mut b = GpuBackend::new(self.gpu.clone(), self.dtype);
        b.graph.classes = self.graph.classes;
        b.graph.int64 = self.graph.int64;
        b.graph.words32 = self.graph.words32;
        (b.pipelined, b.interleave, b.textures, b.fuse_textures) = (self.pipelined, self.interleave, self.textures, self.fuse_textures);
        b
    }

    fn memory_bounds(&self) -> super::MemoryBounds {
        super::MemoryBounds { available: self.gpu.available_memory(), max_binding: Some(self.gpu.max_binding()) }
    }

    fn describe(&self) -> String {
        self.gpu.describe()
    }
    fn matrix(&mut self, label: &str, t: &Tensor) -> Result<GpuWeight> {
        let (n, k) = dims2(label, t)?;
        let linear = self.graph.class(crate::gpu::OpClass::Linear);
        let w = if self.interleave && linear.wide && ops::linear::interleavable(&self.graph, k) {
            if self.textures && linear.texture {
                self.gpu.weight_texture(label, &t.data, n, k, self.dtype)?
            } else {
                self.gpu.weight_interleaved(label, &t.data, n, k, self.dtype)?
            }
        } else {
            self.gpu.weight(label, &t.data, n, k, self.dtype)?
        };
        self.persistent_bytes += w.bytes();
        Ok(w)
    }
    fn conv_weight(&mut self, label: &str, t: &Tensor) -> Result<GpuWeight> {
        if t.shape.len() != 3 {
            return Err(Error::Shape { name: label.into(), expected: "[cout, cin, k]".into(), got: format!("{:?}", t.shape) });
        }
        let texture = self.textures && self.graph.class(crate::gpu::OpClass::Conv).texture;
        let w = ops::conv1d::upload_conv_weight(&self.gpu, label, &t.data, t.shape[0], t.shape[1], t.shape[2], self.dtype, texture)?;
        self.persistent_bytes += w.bytes();
        Ok(w)
    }
    fn codebook(&mut self, label: &str, t: &Tensor) -> Result<GpuWeight> {
        let (n, k) = dims2(label, t)?;
        let w = self.gpu.weight(label, &t.data, n, k, WeightDType::F32)?;
        self.persistent_bytes += w.bytes();
        Ok(w)
    }
    fn constant(&mut self, label: &str, t: &Tensor) -> Result<GpuTensor> {
        let buf = self.gpu.upload_bytes(label, bytemuck::cast_slice(&t.data))?;
        Ok(self.fixed(buf, t.shape.clone()))
    }
    fn state(&mut self, label: &str, shape: &[usize]) -> Result<GpuTensor> {
        let buf = self.gpu.zeros(label, shape.iter().product())?;
        Ok(self.fixed(buf, shape.to_vec()))
    }
    fn kv_cache(&mut self, label: &str, shape: &[usize], head_dim: usize) -> Result<GpuTensor> {
        // In a texture where the attention kernels read one (8-aligned rows keep their views so).
        let readable = ops::attention::reads_kv_texture(&self.graph, head_dim) && shape.last().is_some_and(|c| c % 8 == 0);
        if !(self.textures && self.graph.class(crate::gpu::OpClass::Attention).texture && self.gpu.kv_textures && readable) {
            return self.state(label, shape);
        }
        let (view, bytes) = self.gpu.state_texture(label, shape.iter().product())?;
        self.persistent_bytes += bytes;
        Ok(GpuTensor { t: GTensor { buf: BufRef::Texture(view, bytes), shape: shape.to_vec() }, generation: None })
    }
    fn input(&mut self, t: &Tensor) -> GpuTensor {
        let g = self.graph.input_f32("input", &t.shape, &t.data);
        self.wrap(g)
    }
    fn input_ids(&mut self, ids: &[u32]) -> GpuTensor {
        let g = self.graph.input_u32("ids", &[ids.len()], ids);
        self.wrap(g)
    }
    fn shape(&self, t: &GpuTensor) -> Vec<usize> {
        t.t.shape.clone()
    }
    fn reshape(&mut self, t: &GpuTensor, shape: &[usize]) -> GpuTensor {
        assert_eq!(t.t.numel(), shape.iter().product::<usize>(), "reshape {:?} -> {shape:?}", t.t.shape);
        GpuTensor { t: GTensor { buf: t.t.buf.clone(), shape: shape.to_vec() }, generation: t.generation }
    }

    fn linear(&mut self, x: &GpuTensor, w: &GpuWeight, b: Option<&GpuTensor>, opts: LinearOpts, residual: Option<&GpuTensor>) -> GpuTensor {
        let (x, b, r) = (self.get(x).clone(), b.map(|b| self.get(b).clone()), residual.map(|r| self.get(r).clone()));
        let out = ops::linear::linear(&mut self.graph, &x, w, b.as_ref(), opts, r.as_ref());
        self.wrap(out)
    }
    fn linear_split(&mut self, x: &GpuTensor, w: &GpuWeight, b: Option<&GpuTensor>, opts: LinearOpts, split: usize, dst: &GpuTensor, at: Strides) -> GpuTensor {
        let (x, b, d) = (self.get(x).clone(), b.map(|b| self.get(b).clone()), self.get(dst).clone());
        // A KV cache in a texture too: the kernel writes its texels (or a copy does, see
        // ops::linear).
        let out = ops::linear::linear_split(&mut self.graph, &x, w, b.as_ref(), opts, split, &d, at);
        self.wrap(out)
    }
    fn conv1d(&mut self, x: &GpuTensor, w: &GpuWeight, b: &GpuTensor, spec: ConvSpec, opts: ConvOpts, residual: Option<&GpuTensor>) -> GpuTensor {
        let (x, b, r) = (self.get(x).clone(), self.get(b).clone(), residual.map(|r| self.get(r).clone()));
        let cin = x.shape[2];
        let out = ops::conv1d::conv1d(&mut self.graph, &x, cin, w, &b, spec, opts, r.as_ref());
        self.wrap(out)
    }
    fn layernorm(&mut self, x: &GpuTensor, gamma: &GpuTensor, beta: &GpuTensor, eps: f32) -> GpuTensor {
        let (x, g, b) = (self.get(x).clone(), self.get(gamma).clone(), self.get(beta).clone());
        let out = ops::layernorm::layernorm(&mut self.graph, &x, &g, &b, eps);
        self.wrap(out)
    }
    fn activation(&mut self, x: &GpuTensor, act: Act) -> GpuTensor {
        let x = self.get(x).clone();
        let out = ops::activation::activation(&mut self.graph, &x, act);
        self.wrap(out)
    }
    fn softmax(&mut self, x: &GpuTensor) -> GpuTensor {
        let x = self.get(x).clone();
        let out = ops::softmax::softmax(&mut self.graph, &x);
        self.wrap(out)
    }
    fn gru_cell(&mut self, gi: &GpuTensor, gh: &GpuTensor, h: &GpuTensor, lens: &GpuTensor, step: usize, reverse: bool) -> GpuTensor {
        let (gi, gh, h, lens) = (self.get(gi).clone(), self.get(gh).clone(), self.get(h).clone(), self.get(lens).clone());
        let out = ops::gru::gru_cell(&mut self.graph, &gi, &gh, &h, &lens, step, reverse);
        self.wrap(out)
    }
    fn attention(&mut self, q: View<GpuTensor>, k: View<GpuTensor>, v: View<GpuTensor>, spec: &AttnSpec, mask: Option<&GpuTensor>) -> GpuTensor {
        let (qt, kt, vt) = (self.get(q.0).clone(), self.get(k.0).clone(), self.get(v.0).clone());
        let m = mask.map(|m| self.get(m).clone());
        let out = ops::attention::attention(&mut self.graph, &qt, q.1, &kt, k.1, &vt, v.1, spec, m.as_ref());
        self.wrap(out)
    }
    fn attention_weights(&mut self, q: View<GpuTensor>, k: View<GpuTensor>, spec: &AttnSpec, mask: Option<&GpuTensor>) -> GpuTensor {
        let (qt, kt) = (self.get(q.0).clone(), self.get(k.0).clone());
        let m = mask.map(|m| self.get(m).clone());
        let out = ops::attention::attention_weights(&mut self.graph, &qt, q.1, &kt, k.1, spec, m.as_ref());
        self.wrap(out)
    }
    fn axpby(&mut self, a: &GpuTensor, b: &GpuTensor, alpha: f32, beta: f32) -> GpuTensor {
        let (a, b) = (self.get(a).clone(), self.get(b).clone());
        let out = ops::elementwise::axpby(&mut self.graph, &a, &b, alpha, beta);
        self.wrap(out)
    }
    fn gather(&mut self, sources: &[&GpuTensor], map: &[u32], shape: &[usize]) -> GpuTensor {
        let srcs: Vec<GTensor> = sources.iter().map(|s| self.get(s).clone()).collect();
        let refs: Vec<&GTensor> = srcs.iter().collect();
        let out = ops::gather::gather(&mut self.graph, &refs, map, shape);
        self.wrap(out)
    }
    fn embedding(&mut self, table: &GpuWeight, ids: &GpuTensor, offset: usize, rows: usize) -> GpuTensor {
        let ids = self.get(ids).clone();
        let out = ops::embedding::embedding(&mut self.graph, table, &ids, offset, rows);
        self.wrap(out)
    }
    fn upsample(&mut self, x: &GpuTensor, factor: usize) -> GpuTensor {
        let x = self.get(x).clone();
        let out = ops::upsample::upsample_nearest(&mut self.graph, &x, factor);
        self.wrap(out)
    }
    fn nearest_code(&mut self, x: &GpuTensor, cb: &GpuWeight) -> GpuTensor {
        let x = self.get(x).clone();
        let out = ops::codebook::nearest_code(&mut self.graph, &x, cb);
        self.wrap(out)
    }
    fn sample(&mut self, logits: &GpuTensor, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec) -> GpuTensor {
        let l = self.get(logits).clone();
        let out = ops::sample::sample(&mut self.graph, &l, rows, vocab, offset, stride, spec);
        self.wrap(out)
    }
    fn copy_into(&mut self, src: &GpuTensor, ss: Strides, dst: &GpuTensor, ds: Strides, batch: usize, rows: usize, cols: usize) {
        let (s, d) = (self.get(src).clone(), self.get(dst).clone());
        ops::copy::copy_strided(&mut self.graph, &s, ss, &d, ds, batch, rows, cols);
    }
    fn select(&mut self, src: &GpuTensor, ss: Strides, batch: usize, rows: usize, cols: usize) -> GpuTensor {
        let s = self.get(src).clone();
        let out = self.graph.temp("select", &[batch, rows, cols]);
        ops::copy::copy_strided(&mut self.graph, &s, ss, &out, super::strides(0, cols, rows * cols), batch, rows, cols);
        self.wrap(out)
    }
    fn fetch(&mut self, f32s: &[&GpuTensor], ids: &[&GpuTensor]) -> Result<(Vec<Tensor>, Vec<Vec<u32>>)> {
        let outs: Vec<GTensor> = f32s.iter().chain(ids.iter()).map(|t| self.get(t).clone()).collect();
        let bytes = self.start_pass(&outs)?.wait(&self.gpu)?;
        let mut f = Vec::new();
        let mut u = Vec::new();
        for (i, b) in bytes.into_iter().enumerate() {
            if i < f32s.len() {
                f.push(Tensor { shape: outs[i].shape.clone(), data: bytemuck::pod_collect_to_vec(&b) });
            } else {
                u.push(bytemuck::pod_collect_to_vec(&b));
            }
        }
        Ok((f, u))
    }
    fn sample_into(&mut self, logits: &GpuTensor, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec, dst: &GpuTensor) {
        let (l, d) = (self.get(logits).clone(), self.get(dst).clone());
        ops::sample::sample_into(&mut self.graph, &l, rows, vocab, offset, stride, spec, &d);
    }
    fn begin_read_ids(&mut self, t: &GpuTensor) -> Result<super::IdsRead> {
        let out = self.get(t).clone();
        let submitted = self.start_pass(&[out])?;
        let n = self.next_read;
        self.next_read += 1;
        self.in_flight.push_back((n, submitted));
        Ok(super::IdsRead::Pending(n))
    }
    fn finish_read_ids(&mut self, read: super::IdsRead) -> Result<Vec<u32>> {
        let n = match read {
            super::IdsRead::Ready(ids) => return Ok(ids),
            super::IdsRead::Pending(n) => n,
        };
        // Older reads nobody finished (a generation that failed midway) are waited for and dropped.
        while let Some((m, _)) = self.in_flight.front() {
            if *m >= n {
                break;
            }
            let (_, stale) = self.in_flight.pop_front().expect("front exists");
            let _ = stale.wait(&self.gpu);
        }
        match self.in_flight.pop_front() {
            Some((m, submitted)) if m == n => Ok(bytemuck::pod_collect_to_vec(&submitted.wait(&self.gpu)?[0])),
            other => {
                if let Some(o) = other {
                    self.in_flight.push_front(o);
                }
                Err(Error::invalid(format!("id read {n} is not in flight (each read finishes once)")))
            }
        }
    }
    fn pipelines_decode(&self) -> bool {
        self.pipelined
    }
}
