//! A forward pass as a plan: dispatches over named buffers, recorded first, then planned
//! (intermediates assigned to reusable allocations by lifetime), then run ([`super::pass`]) with
//! one command encoder, one compute pass and one readback.

use super::plan::{assign, Assignment, Lifetime};
use super::shaders::Kernel;
use super::Gpu;
use crate::error::Result;
use std::fmt::Write as _;
use std::sync::Arc;

/// Where a tensor's data lives.
#[derive(Clone, Debug)]
pub enum BufRef {
    /// An intermediate of this graph (index into its buffer table).
    Temp(usize),
    /// A persistent device buffer (weights, KV caches, uploaded inputs kept across runs).
    Fixed(Arc<wgpu::Buffer>),
    /// A weight matrix in a texture (see [`super::WeightMemory::Texture`]); read-only, bound
    /// as a read-only `texture_storage_2d<rgba32uint, read>`. Texels of 16 bytes: `bytes` is texels x 16.
    Texture(Arc<wgpu::TextureView>, u64),
    /// One of the device's two input textures (`Gpu::input_texture`), of at least the graph's
    /// `input_texture_bytes`: the matmuls and convs on texture weights copy their input rows into
    /// texture 0 (written as a storage texture) and read them from it. Texture 1 is written only
    /// by [`Graph::fuse_texture_outputs`], for a matmul whose output goes straight into the next
    /// one's input while it reads its own from texture 0.
    InputTexture(u8),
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

#[derive(Clone)]
pub(super) struct TempBuf {
    pub(super) name: String,
    pub(super) bytes: u64,
    pub(super) init: Option<Vec<u8>>,
}

#[derive(Clone)]
pub(super) struct Dispatch {
    pub(super) kernel: Kernel,
    pub(super) params: Vec<u32>,
    pub(super) bindings: Vec<(BufRef, Access)>,
    /// Each binding's reach as its launcher stated it (the guard-band runs bind exactly that).
    pub(super) reaches: Vec<super::bounds::Reach>,
    pub(super) groups: [u32; 3],
    pub(super) label: String,
    /// What [`Graph::fuse_texture_outputs`] may do with this dispatch.
    pub(super) fusion: Fusion,
}

/// A dispatch's part in the input-texture rewrite ([`Graph::fuse_texture_outputs`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Fusion {
    None,
    /// Its output is one whole temp, and the kernel's `OUT_TEX` variant writes it into the input
    /// texture instead (texel i = elements 4i..4i+4). The output's binding may be repeated at
    /// the end (a linear's unused split destination); the variant declares neither.
    TextureOutput,
    /// It copies the whole of this temp, contiguous, into the input texture from texel 0.
    InputTextureCopy(usize),
}

/// A recorded forward pass. Build it with the op launchers in [`crate::ops`], then [`Graph::run`].
#[derive(Default, Clone)]
pub struct Graph {
    pub(super) temps: Vec<TempBuf>,
    pub(super) dispatches: Vec<Dispatch>,
    /// The device's subgroup width that subgroup kernel variants are built for, 0 for none (see
    /// [`crate::gpu::Gpu::lanes`]). Weights stored for the 32-byte-word kernels are read by them
    /// whatever the family.
    pub lanes: u32,
    /// Each operator class's kernel variant (see [`crate::gpu::Choices`]).
    pub classes: [super::Variant; 4],
    /// Shaders have subgroup operations of any size (see [`crate::gpu::Gpu::subgroup_ops`]).
    pub subgroup_ops: bool,
    /// Launchers may read f16 weights as 64-bit words (see [`crate::gpu::Gpu::int64`]).
    pub int64: bool,
    /// Kernels without weights may move 32-byte words (see [`crate::gpu::Gpu::words32`]).
    pub words32: bool,
    /// Matmuls and convs on texture weights read their input from a texture too (see
    /// [`crate::gpu::Gpu::textures`]).
    pub texture_inputs: bool,
    /// Bytes of the input texture the recorded matmuls need (0: none).
    pub(crate) input_texture_bytes: u64,
    /// The temp of [`Graph::placeholder`], once made.
    placeholder: Option<usize>,
    /// Why a launcher refused to record a dispatch (the first refusal): the pass then runs
    /// nothing ([`Graph::check`]).
    pub(super) refused: Option<String>,
}

/// Size of one params slot in the shared uniform buffer (covers every adapter's offset alignment).
pub(super) const PARAM_SLOT: u64 = 256;

impl Graph {
    /// What the launchers of `class` may pick.
    pub fn class(&self, class: super::OpClass) -> super::choice::ClassKernels {
        let v = self.classes[class as usize];
        let subgroups = v.family == super::KernelFamily::Subgroup && self.lanes != 0;
        super::choice::ClassKernels { subgroups, coalesced: v.family == super::KernelFamily::Coalesced, wide: v.wide && subgroups, texture: v.texture && v.wide && subgroups }
    }

    /// `defines` with this graph's `LANES=N`: a subgroup kernel variant built for its width.
    pub fn lanes_variant(&self, defines: &'static [&'static str]) -> &'static [&'static str] {
        assert!(self.lanes != 0, "a subgroup kernel on a device without fixed-width subgroups");
        super::shaders::with_defines(defines, &[super::shaders::lanes_define(self.lanes)])
    }

    /// An empty graph with this one's kernel-variant choices.
    pub fn empty_like(&self) -> Self {
        Graph { lanes: self.lanes, classes: self.classes, subgroup_ops: self.subgroup_ops, int64: self.int64, words32: self.words32, texture_inputs: self.texture_inputs, ..Self::default() }
    }

    /// An empty graph whose launchers pick the kernel variants `gpu` is fastest with.
    pub fn for_gpu(gpu: &crate::gpu::Gpu) -> Self {
        Graph { lanes: gpu.lanes, classes: super::Choices::for_gpu(gpu).on(gpu), subgroup_ops: gpu.subgroup_ops, int64: gpu.int64, words32: gpu.words32, texture_inputs: gpu.textures, ..Self::default() }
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

    /// A 4-byte temp that no kernel reads or writes, shared by the dispatches of this graph that
    /// must bind something to a binding their variant leaves unused (a linear without bias, an
    /// attention without additive mask).
    /// Binding a real operand there instead would count as a use of it and keep
    /// [`Graph::fuse_texture_outputs`] from fusing its producer.
    pub fn placeholder(&mut self) -> GTensor {
        let t = *self.placeholder.get_or_insert_with(|| {
            self.temps.push(TempBuf { name: "unused binding".into(), bytes: 4, init: None });
            self.temps.len() - 1
        });
        GTensor { buf: BufRef::Temp(t), shape: vec![1] }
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

    /// Records one dispatch of `op`, or refuses it (see [`super::bounds`]): `params` are the
    /// kernel's uniform words (u32 or f32 bits), `binds` its storage buffers in binding order (from
    /// binding 1), each with the range the kernel may touch. A binding whose range runs past what
    /// is bound there, or a dispatch too large for one dispatch call, is not recorded and refuses
    /// the pass instead. After a refusal nothing more is recorded.
    pub(crate) fn dispatch(&mut self, op: &str, label: impl Into<String>, kernel: Kernel, params: &[u32], binds: &[super::bounds::Bind], groups: [u32; 3]) {
        assert!(params.len() * 4 <= PARAM_SLOT as usize, "too many params");
        if self.refused.is_some() {
            return;
        }
        let label = label.into();
        if let Some(why) = self.out_of_range(op, &label, binds) {
            self.refused = Some(why);
            return;
        }
        if groups.iter().any(|&g| g > super::MAX_GROUPS_PER_DIM) {
            self.refuse(op, format!("{label} needs {groups:?} workgroups, more than {} in a dimension", super::MAX_GROUPS_PER_DIM));
            return;
        }
        self.dispatches.push(Dispatch {
            kernel,
            params: params.to_vec(),
            bindings: binds.iter().map(|b| (b.buf.clone(), b.access)).collect(),
            reaches: binds.iter().map(|b| b.reach).collect(),
            groups,
            label,
            fusion: Fusion::None,
        });
    }

    /// Refuses the pass: a launcher could not record `op` as asked (`why`). The first refusal is
    /// kept; [`Graph::check`] and [`Graph::submit`] return it.
    pub fn refuse(&mut self, op: &str, why: impl std::fmt::Display) {
        if self.refused.is_none() {
            self.refused = Some(format!("{op}: {why}"));
        }
    }

    /// The refusal recorded so far, if any (see [`Graph::refuse`]).
    pub fn refusal(&self) -> Option<&str> {
        self.refused.as_deref()
    }

    /// `Err` with the first refusal: the pass must not run.
    pub fn check(&self) -> crate::error::Result<()> {
        match &self.refused {
            Some(why) => Err(crate::error::Error::Invalid(why.clone())),
            None => Ok(()),
        }
    }

    /// Notes that the dispatch just recorded has an `OUT_TEX` variant that
    /// [`Graph::fuse_texture_outputs`] may switch it to.
    pub fn texture_output_capable(&mut self) {
        if self.refused.is_some() {
            return; // the dispatch was not recorded
        }
        let d = self.dispatches.last_mut().expect("a dispatch to mark");
        d.fusion = Fusion::TextureOutput;
    }

    /// Notes that the dispatch just recorded copies all of `src`, contiguous, into the input
    /// texture (see [`Fusion::InputTextureCopy`]); a no-op for anything but a temp of that size.
    pub(crate) fn input_texture_copy_of(&mut self, src: &GTensor, bytes: u64) {
        if self.refused.is_some() {
            return;
        }
        if let BufRef::Temp(t) = src.buf {
            if self.temps[t].bytes == bytes {
                self.dispatches.last_mut().expect("a dispatch to mark").fusion = Fusion::InputTextureCopy(t);
            }
        }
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
                // Never used (a producer's output that Graph::fuse_texture_outputs sent to a
                // texture, or an unused input): no allocation.
                *lt = Lifetime { bytes: 0, first: 0, last: 0 };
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
        if let Some(why) = &self.refused {
            let _ = writeln!(s, "refused (nothing runs): {why}");
        }
        let name = |b: &BufRef| match b {
            BufRef::Temp(i) => format!("{}@slot{}", self.temps[*i].name, a.slot_of[*i]),
            BufRef::Fixed(buf) => format!("fixed[{}B]", buf.size()),
            BufRef::Texture(_, bytes) => format!("texture[{bytes}B]"),
            BufRef::InputTexture(i) => format!("input texture {i}[{}B]", self.input_texture_bytes),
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

    /// [`Graph::run`] with every output decoded as f32.
    pub fn run_f32(self, gpu: &Gpu, outputs: &[&GTensor]) -> Result<Vec<Vec<f32>>> {
        Ok(self.run(gpu, outputs)?.into_iter().map(|b| bytemuck::pod_collect_to_vec::<u8, f32>(&b)).collect())
    }
}
