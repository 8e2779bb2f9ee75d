//! Shapes and options shared by the kernel launchers and their scalar references.

/// Activation fused into an epilogue (values match `ACT_*` in `shaders/common.wgsl`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Act {
    /// Identity.
    #[default]
    None = 0,
    /// max(x, 0).
    Relu = 1,
    /// x/2 (1 + erf(x/sqrt 2)), torch's default GELU.
    Gelu = 2,
    /// x sigmoid(1.702 x), CLIP's QuickGELU.
    QuickGelu = 3,
    /// max(x, 0) + 0.2 min(x, 0): `nn.LeakyReLU(0.2)`, the T2M evaluator's activation
    /// ([`LEAKY_SLOPE`]).
    LeakyRelu = 4,
}

/// The negative slope of [`Act::LeakyRelu`] (`LEAKY_SLOPE` in `shaders/common.wgsl`): the only
/// one the models use.
pub const LEAKY_SLOPE: f32 = 0.2;

impl Act {
    /// The define that fixes this activation in a kernel's epilogue (`act_fixed` in
    /// `common.wgsl`); none for the identity.
    pub fn define(self) -> Option<&'static str> {
        match self {
            Act::None => None,
            Act::Relu => Some("ACT_RELU"),
            Act::Gelu => Some("ACT_GELU"),
            Act::QuickGelu => Some("ACT_QUICK_GELU"),
            Act::LeakyRelu => Some("ACT_LEAKY_RELU"),
        }
    }
}

/// Options of a linear layer beyond its operands.
#[derive(Clone, Copy, Debug, Default)]
pub struct LinearOpts {
    /// Activation after the bias.
    pub act: Act,
    /// ReLU applied to the input as it is loaded.
    pub x_relu: bool,
}

/// A 1-D convolution over time-major `[batch, t, cin]` activations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvSpec {
    /// Kernel taps.
    pub ksize: usize,
    /// Stride in time.
    pub stride: usize,
    /// Zero padding on both ends.
    pub pad: usize,
    /// Dilation.
    pub dil: usize,
    /// Nearest upsampling factor applied to the input first (1 = none).
    pub up: usize,
}

impl ConvSpec {
    /// Output length for an input of `t_in` steps (torch's formula).
    pub fn t_out(&self, t_in: usize) -> usize {
        let span = self.dil * (self.ksize - 1) + 1;
        let len = t_in * self.up + 2 * self.pad;
        if len < span { 0 } else { (len - span) / self.stride + 1 }
    }
}

/// Options of a convolution beyond its operands.
#[derive(Clone, Copy, Debug, Default)]
pub struct ConvOpts {
    /// Activation after the bias.
    pub act: Act,
    /// ReLU applied to the input as it is loaded (pre-activation residual blocks).
    pub x_relu: bool,
}

/// A strided view of a tensor's elements: `offset + b * batch_stride + row * row_stride + col`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Strides {
    /// First element.
    pub offset: usize,
    /// Elements between rows.
    pub row_stride: usize,
    /// Elements between batch entries.
    pub batch_stride: usize,
}

/// Attention masking rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskKind {
    /// Every key visible.
    None,
    /// Query i (at absolute position `q_pos0 + i`) sees keys `0..=q_pos0 + i`.
    Causal,
    /// An additive `[q_len, kv_len]` mask tensor.
    Additive,
}

/// Shapes of a multi-head attention call.
#[derive(Clone, Copy, Debug)]
pub struct AttnSpec {
    /// Independent sequences.
    pub batch: usize,
    /// Query rows per sequence.
    pub q_len: usize,
    /// Key/value rows per sequence.
    pub kv_len: usize,
    /// Heads.
    pub heads: usize,
    /// Dimension per head (a multiple of 4, at most 128).
    pub head_dim: usize,
    /// Score scale, usually 1/sqrt(head_dim).
    pub scale: f32,
    /// Masking rule.
    pub mask: MaskKind,
    /// Absolute position of query row 0 (for the causal rule).
    pub q_pos0: usize,
}

/// How one row's next token is drawn from its logits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowDraw {
    /// Argmax instead of a draw.
    pub greedy: bool,
    /// Host seed of the counter-based generator.
    pub seed: u64,
    /// The row's stream under that seed: its draws depend on (seed, stream, step) only, so a
    /// sequence draws the same in any batch, at any row.
    pub stream: u32,
    /// Softmax temperature.
    pub temperature: f32,
    /// Keep only the k largest logits (0 = all).
    pub top_k: usize,
    /// The spec's `mask_id` is excluded while `step < min_tokens` (END before the minimum).
    pub min_tokens: u32,
}

impl Default for RowDraw {
    fn default() -> Self {
        RowDraw { greedy: false, seed: 0, stream: 0, temperature: 1.0, top_k: 0, min_tokens: 0 }
    }
}

/// The id the sampler writes for a row whose logits hold a NaN or +inf (what no softmax can
/// draw from; -inf, a class ruled out, is fine): the caller reports it as an error naming the
/// step ([`crate::model::sampler`]), never as a code. `shaders/sample.wgsl` writes the same;
/// exact as an f32 too (the CPU backend keeps ids in f32 tensors), and past any vocabulary.
pub const NON_FINITE_ID: u32 = 0xffff_ff00;

/// How the next token of each row of a batch is chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleSpec {
    /// Step counter (mixed into the draws).
    pub step: u32,
    /// A class rows never choose while `step < min_tokens` (END).
    pub mask_id: Option<u32>,
    /// One draw per row.
    pub rows: Vec<RowDraw>,
}

impl SampleSpec {
    /// `rows` rows drawing like `draw`, row r on stream `draw.stream + r`.
    pub fn same(rows: usize, draw: RowDraw, step: u32, mask_id: Option<u32>) -> Self {
        SampleSpec { step, mask_id, rows: (0..rows as u32).map(|r| RowDraw { stream: draw.stream.wrapping_add(r), ..draw }).collect() }
    }

    /// The draws as the kernel reads them: 8 words per row.
    pub fn packed(&self) -> Vec<u32> {
        let mut v = Vec::with_capacity(self.rows.len() * 8);
        for d in &self.rows {
            let inv_t = if d.greedy { 1.0 } else { 1.0 / d.temperature };
            v.extend([d.seed as u32, (d.seed >> 32) as u32, d.stream, inv_t.to_bits(), d.top_k.min(u32::MAX as usize) as u32, d.min_tokens, d.greedy as u32, 0]);
        }
        v
    }
}
