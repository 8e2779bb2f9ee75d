//! Which kernel variants each class of operator runs: a device's defaults (from its adapter
//! profile, [`Choices::for_gpu`]), a kernel family forced for tests and `selftest`, or the
//! measured winners of `attt2m tune` ([`crate::diag::tune`]).

use super::{Gpu, KernelFamily};

/// The operator classes that choose their kernels independently. Linear layers (matmuls and
/// GEMVs) choose together: their weights are stored once, in the layout their kernels read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OpClass {
    /// Linear layers: CLIP, the transformer's projections and FFNs (prefill matmuls and decode GEMVs), codebook distances.
    Linear,
    /// The VQ-VAE's 1-D temporal convolutions.
    Conv,
    /// LayerNorm.
    Norm,
    /// Body-part, cross- and causal self-attention, and the KV caches' layout.
    Attention,
}

impl OpClass {
    /// Every class.
    pub const ALL: [OpClass; 4] = [OpClass::Linear, OpClass::Conv, OpClass::Norm, OpClass::Attention];

    /// Its name in tables and the tune cache.
    pub fn label(self) -> &'static str {
        match self {
            OpClass::Linear => "linear",
            OpClass::Conv => "conv",
            OpClass::Norm => "norm",
            OpClass::Attention => "attention",
        }
    }
}

/// One class's variant: a family and, in the subgroup family, 32-byte weight words and weights
/// (or KV caches) in textures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Variant {
    /// Kernel family.
    pub family: KernelFamily,
    /// 32-byte weight words (see [`Gpu::wide`]).
    pub wide: bool,
    /// With `wide`, weights in textures (see [`Gpu::textures`]).
    pub texture: bool,
}

impl Default for Variant {
    fn default() -> Self {
        Variant::PORTABLE
    }
}

/// What a launcher of one class may pick, from its [`Variant`] and the device.
#[derive(Clone, Copy, Debug)]
pub struct ClassKernels {
    /// The subgroup kernels (built for the device's fixed subgroup width).
    pub subgroups: bool,
    /// The coalesced (GPU-shaped) kernels.
    pub coalesced: bool,
    /// 32-byte weight words.
    pub wide: bool,
    /// Weights (KV caches) in textures, where `wide`.
    pub texture: bool,
}

impl Variant {
    /// The portable kernels.
    pub const PORTABLE: Variant = Variant { family: KernelFamily::Portable, wide: false, texture: false };

    /// Its name in tables.
    pub fn label(self) -> &'static str {
        if self.texture {
            "texture"
        } else if self.wide {
            "wide"
        } else {
            self.family.label()
        }
    }

    /// The same variant as `class` sees it: layernorm has no weights to read wide or from a texture.
    pub fn for_class(self, class: OpClass) -> Variant {
        match class {
            OpClass::Norm => Variant { wide: false, texture: false, ..self },
            _ => self,
        }
    }

    /// What `gpu` can run of it: the subgroup family needs fixed-width subgroups, wide words
    /// 64-bit integers, textures a CPU device.
    pub fn clamp(self, gpu: &Gpu) -> Variant {
        if self.family == KernelFamily::Subgroup && gpu.lanes == 0 {
            return Variant::PORTABLE;
        }
        let wide = self.wide && self.family == KernelFamily::Subgroup && gpu.wide;
        Variant { family: self.family, wide, texture: self.texture && wide && gpu.textures }
    }
}

/// Where a choice came from (printed by `selftest` and `bench`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Why {
    /// The adapter profile's default.
    Profile(&'static str),
    /// Forced (tests, `selftest` rows, `ATTT2M_*` variables).
    Forced,
    /// Measured by `attt2m tune` (the cache file).
    Tuned(String),
}

/// Each class's variant.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Choices {
    /// Indexed by [`OpClass`] as in [`OpClass::ALL`].
    pub by_class: [Variant; 4],
    /// Why.
    pub why: Why,
}

impl Choices {
    /// One variant for every class.
    pub fn uniform(v: Variant, why: Why) -> Choices {
        Choices { by_class: [v; 4], why }
    }

    /// The adapter profile's defaults: CPU devices (lavapipe) run the subgroup family with wide
    /// words and textures where they have fixed-width subgroups (register-blocked, one stream
    /// per lane); GPUs the coalesced family for linear layers (workgroup-tiled GEMM, cooperative
    /// GEMV) and the subgroup kernels for the rest where their subgroups have a fixed width;
    /// anything else (GL, varying widths) the portable kernels, coalesced on GPUs.
    pub fn for_gpu(gpu: &Gpu) -> Choices {
        use super::AdapterProfile;
        let coalesced = Variant { family: KernelFamily::Coalesced, wide: false, texture: false };
        let forced = gpu.options.adapter_profile != AdapterProfile::Auto;
        if gpu.options.coalesced.is_some() {
            let sub = Variant { family: KernelFamily::Subgroup, wide: gpu.profile == AdapterProfile::Cpu, texture: true }.clamp(gpu);
            let v = if gpu.coalesced { coalesced } else if gpu.lanes != 0 { sub } else { Variant::PORTABLE };
            return Choices::uniform(v, Why::Forced);
        }
        let lanes = gpu.lanes != 0;
        let why = |auto: &'static str, forced_text: &'static str| Why::Profile(if forced { forced_text } else { auto });
        match (gpu.profile, lanes) {
            (AdapterProfile::Cpu, true) => {
                let sub = Variant { family: KernelFamily::Subgroup, wide: true, texture: true }.clamp(gpu);
                Choices::uniform(sub, why("CPU device with fixed-width subgroups", "CPU device with fixed-width subgroups, forced by ATTT2M_ADAPTER_PROFILE=cpu"))
            }
            (AdapterProfile::Cpu, false) => Choices::uniform(Variant::PORTABLE, why("CPU device without fixed-width subgroups", "CPU device without fixed-width subgroups, forced by ATTT2M_ADAPTER_PROFILE=cpu")),
            (AdapterProfile::Portable, _) => Choices::uniform(Variant::PORTABLE, Why::Profile("portable kernels, forced by ATTT2M_ADAPTER_PROFILE=portable")),
            // A GPU's subgroup kernels read vec4s: the 32-byte words and textures are CPU-device
            // variants (`attt2m tune` may still measure them faster on a GPU).
            (_, true) => {
                let sub = Variant { family: KernelFamily::Subgroup, wide: false, texture: false };
                Choices { by_class: [coalesced, sub, sub, sub], why: why("GPU with fixed-width subgroups", "GPU with fixed-width subgroups, forced by ATTT2M_ADAPTER_PROFILE=gpu") }
            }
            (_, false) => Choices::uniform(coalesced, why("GPU without fixed-width subgroups", "GPU without fixed-width subgroups, forced by ATTT2M_ADAPTER_PROFILE=gpu")),
        }
    }

    /// Each class's variant as `gpu` runs it (in [`OpClass::ALL`] order; [`Variant::clamp`]).
    pub fn on(&self, gpu: &Gpu) -> [Variant; 4] {
        OpClass::ALL.map(|c| self.of(c).clamp(gpu))
    }

    /// The variant of `class`.
    pub fn of(&self, class: OpClass) -> Variant {
        self.by_class[class as usize].for_class(class)
    }

    /// Sets the variant of `class`.
    pub fn set(&mut self, class: OpClass, v: Variant) {
        self.by_class[class as usize] = v;
    }
}
