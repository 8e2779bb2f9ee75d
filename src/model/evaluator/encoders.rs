//! The T2M evaluator's three encoders (Guo et al. 2022, `models/modules.py`), as AttT2M's
//! evaluation loads them: `MovementConvEncoder`, `TextEncoderBiGRUCo`, `MotionEncoderBiGRUCo`.
//! Every size comes from the checkpoint's shapes. Dropout is inactive (eval mode).

use super::gru::BiGru;
use crate::backend::Backend;
use crate::io::weights::WeightStore;
use crate::model::transformer::layers::{LayerNorm, Linear};
use crate::ops::{Act, ConvOpts, ConvSpec, LinearOpts};
use crate::{Error, Result, Tensor};

/// The movement encoder's convolutions: kernel 4, stride 2, padding 1 (time halves each).
pub const MOVEMENT_CONV: ConvSpec = ConvSpec { ksize: 4, stride: 2, pad: 1, dil: 1, up: 1 };

fn dims(s: &WeightStore, name: &str, rank: usize) -> Result<Vec<usize>> {
    let shape = s.shape(name).ok_or_else(|| Error::format(&s.path, format!("missing tensor `{name}`")))?;
    if shape.len() != rank {
        return Err(Error::Shape { name: name.into(), expected: format!("a {rank}-D tensor"), got: format!("shape {shape:?} (in {})", s.path.display()) });
    }
    Ok(shape.to_vec())
}

/// `MovementConvEncoder(input, hidden, output)`: `Conv1d(k4 s2 p1) → LeakyReLU(0.2)` twice, then
/// `out_net` (a Linear), over `[batch, t, input]` (the motion without its 4 foot-contact
/// channels): `[batch, t / 4, output]`.
pub struct MovementEncoder<B: Backend> {
    conv: [(B::W, B::T); 2],
    out_net: Linear<B>,
    /// Input channels (the motion's minus 4).
    pub input: usize,
    /// Output channels.
    pub output: usize,
}

impl<B: Backend> MovementEncoder<B> {
    /// Loads `{p}main.0`, `{p}main.3` (convs) and `{p}out_net`.
    pub fn load(b: &mut B, s: &WeightStore, p: &str) -> Result<Self> {
        let w0 = dims(s, &format!("{p}main.0.weight"), 3)?;
        let (hidden, input) = (w0[0], w0[1]);
        let w3 = dims(s, &format!("{p}main.3.weight"), 3)?;
        let output = w3[0];
        let mut conv = |name: &str, cout: usize, cin: usize| -> Result<(B::W, B::T)> {
            let w = s.f32_shaped(&format!("{p}{name}.weight"), &[cout, cin, MOVEMENT_CONV.ksize])?;
            let bias = s.f32_shaped(&format!("{p}{name}.bias"), &[cout])?;
            Ok((b.conv_weight(&format!("{p}{name}"), &w)?, b.constant(&format!("{p}{name}.bias"), &bias)?))
        };
        let conv = [conv("main.0", hidden, input)?, conv("main.3", output, hidden)?];
        let out_net = Linear::load(b, s, &format!("{p}out_net"), output, output, true)?;
        Ok(MovementEncoder { conv, out_net, input, output })
    }

    /// Records the encoder over `x` `[batch, t, input]`.
    pub fn forward(&self, b: &mut B, x: &B::T) -> B::T {
        let leaky = ConvOpts { act: Act::LeakyRelu, x_relu: false };
        let h = b.conv1d(x, &self.conv[0].0, &self.conv[0].1, MOVEMENT_CONV, leaky, None);
        let h = b.conv1d(&h, &self.conv[1].0, &self.conv[1].1, MOVEMENT_CONV, leaky, None);
        self.out_net.forward(b, &h, LinearOpts::default(), None)
    }

    /// Steps of the output for `t` input frames.
    pub fn steps(&self, t: usize) -> usize {
        MOVEMENT_CONV.t_out(MOVEMENT_CONV.t_out(t))
    }
}

/// The co-embedding head of both GRU encoders, `output_net`: `Linear(2h, h) → LayerNorm(h) →
/// LeakyReLU(0.2) → Linear(h, out)` on the concatenated last states. The first Linear is kept as
/// its two halves, so the concatenation is never built: `W[:, :h] h_fwd + W[:, h:] h_rev + b`.
pub struct CoHead<B: Backend> {
    w_fwd: B::W,
    w_rev: B::W,
    b0: B::T,
    norm: LayerNorm<B>,
    out: Linear<B>,
    /// Embedding size.
    pub output: usize,
}

impl<B: Backend> CoHead<B> {
    /// Loads `{p}output_net.{0,1,3}` for GRU states of `hidden` per direction.
    pub fn load(b: &mut B, s: &WeightStore, p: &str, hidden: usize) -> Result<Self> {
        let name = format!("{p}output_net.0.weight");
        let w = s.f32_shaped(&name, &[hidden, 2 * hidden])?;
        let half = |from: usize| -> Result<Tensor> {
            let data = (0..hidden).flat_map(|r| w.data[r * 2 * hidden + from..r * 2 * hidden + from + hidden].iter().copied()).collect();
            Tensor::new(vec![hidden, hidden], data)
        };
        let (wf, wr) = (half(0)?, half(hidden)?);
        let b0 = s.f32_shaped(&format!("{p}output_net.0.bias"), &[hidden])?;
        let output = dims(s, &format!("{p}output_net.3.weight"), 2)?[0];
        Ok(CoHead {
            w_fwd: b.matrix(&format!("{name}[:, :{hidden}]"), &wf)?,
            w_rev: b.matrix(&format!("{name}[:, {hidden}:]"), &wr)?,
            b0: b.constant(&format!("{p}output_net.0.bias"), &b0)?,
            norm: LayerNorm::load(b, s, &format!("{p}output_net.1"), hidden)?,
            out: Linear::load(b, s, &format!("{p}output_net.3"), output, hidden, true)?,
            output,
        })
    }

    /// Records the head on the last forward and reverse states.
    pub fn forward(&self, b: &mut B, last: &[B::T; 2]) -> B::T {
        let y = b.linear(&last[0], &self.w_fwd, Some(&self.b0), LinearOpts::default(), None);
        let y = b.linear(&last[1], &self.w_rev, None, LinearOpts::default(), Some(&y));
        let y = self.norm.forward(b, &y);
        let y = b.activation(&y, Act::LeakyRelu);
        self.out.forward(b, &y, LinearOpts::default(), None)
    }
}

/// `TextEncoderBiGRUCo(word, pos, hidden, output)`: `input_emb(word_embs + pos_emb(pos_ohot))`,
/// the bi-GRU over each caption's own length, then [`CoHead`].
pub struct TextEncoder<B: Backend> {
    pos_emb: Linear<B>,
    input_emb: Linear<B>,
    gru: BiGru<B>,
    head: CoHead<B>,
    /// Word vector size (GloVe: 300).
    pub word: usize,
    /// Part-of-speech classes (15).
    pub pos: usize,
}

impl<B: Backend> TextEncoder<B> {
    /// Loads `{p}pos_emb`, `{p}input_emb`, `{p}gru`, `{p}hidden`, `{p}output_net`.
    pub fn load(b: &mut B, s: &WeightStore, p: &str) -> Result<Self> {
        let pw = dims(s, &format!("{p}pos_emb.weight"), 2)?;
        let (word, pos) = (pw[0], pw[1]);
        let gru = BiGru::load(b, s, p)?;
        Ok(TextEncoder {
            pos_emb: Linear::load(b, s, &format!("{p}pos_emb"), word, pos, true)?,
            input_emb: Linear::load(b, s, &format!("{p}input_emb"), gru.input, word, true)?,
            head: CoHead::load(b, s, p, gru.hidden)?,
            gru,
            word,
            pos,
        })
    }

    /// Embedding size.
    pub fn output(&self) -> usize {
        self.head.output
    }

    /// Records the encoder on `word_embs` `[batch, l, word]` and `pos_ohot` `[batch, l, pos]`
    /// with caption lengths `cap_lens`: `[batch, output]`.
    pub fn forward(&self, b: &mut B, word_embs: &B::T, pos_ohot: &B::T, cap_lens: &[usize]) -> Result<B::T> {
        // word_embs + pos_emb(pos_ohot), the sum fused as the linear's residual.
        let inputs = self.pos_emb.forward(b, pos_ohot, LinearOpts::default(), Some(word_embs));
        let x = self.input_emb.forward(b, &inputs, LinearOpts::default(), None);
        let last = self.gru.forward(b, &x, cap_lens)?;
        Ok(self.head.forward(b, &last))
    }
}

/// `MotionEncoderBiGRUCo(input, hidden, output)`: `input_emb` on the movement features, the
/// bi-GRU over each motion's `m_len / unit_length` steps, then [`CoHead`].
pub struct MotionEncoder<B: Backend> {
    input_emb: Linear<B>,
    gru: BiGru<B>,
    head: CoHead<B>,
    /// Movement feature size.
    pub input: usize,
}

impl<B: Backend> MotionEncoder<B> {
    /// Loads `{p}input_emb`, `{p}gru`, `{p}hidden`, `{p}output_net`.
    pub fn load(b: &mut B, s: &WeightStore, p: &str) -> Result<Self> {
        let input = dims(s, &format!("{p}input_emb.weight"), 2)?[1];
        let gru = BiGru::load(b, s, p)?;
        Ok(MotionEncoder {
            input_emb: Linear::load(b, s, &format!("{p}input_emb"), gru.input, input, true)?,
            head: CoHead::load(b, s, p, gru.hidden)?,
            gru,
            input,
        })
    }

    /// Embedding size.
    pub fn output(&self) -> usize {
        self.head.output
    }

    /// Records the encoder on movements `[batch, steps, input]` with `lens` steps each:
    /// `[batch, output]`.
    pub fn forward(&self, b: &mut B, movements: &B::T, lens: &[usize]) -> Result<B::T> {
        let x = self.input_emb.forward(b, movements, LinearOpts::default(), None);
        let last = self.gru.forward(b, &x, lens)?;
        Ok(self.head.forward(b, &last))
    }
}
