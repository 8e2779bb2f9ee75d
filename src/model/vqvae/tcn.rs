//! The temporal part of the encoder (spec §2.2) and the building blocks the decoder shares:
//! a Conv1d with its geometry, the pre-activation ResConv1DBlock and Resnet1D.

use super::config::{Names, VqConfig};
use crate::backend::Backend;
use crate::ops::{Act, ConvOpts, ConvSpec};
use crate::Result;

/// One `nn.Conv1d` (weight `[cout, cin, k]`, bias `[cout]`) with its stride, padding, dilation.
pub struct Conv<B: Backend> {
    w: B::W,
    b: B::T,
    /// Geometry of the convolution.
    pub spec: ConvSpec,
    /// Output channels.
    pub cout: usize,
}

impl<B: Backend> Conv<B> {
    /// Loads `{name}.weight` / `{name}.bias`, checking both shapes.
    pub fn load(b: &mut B, n: &Names, name: &str, cout: usize, cin: usize, spec: ConvSpec) -> Result<Self> {
        let w = n.tensor(&format!("{name}.weight"), &[cout, cin, spec.ksize])?;
        let bias = n.tensor(&format!("{name}.bias"), &[cout])?;
        let full = n.full(name);
        Ok(Conv { w: b.conv_weight(&full, &w)?, b: b.constant(&full, &bias)?, spec, cout })
    }

    /// Convolution of `[batch, t, cin]` with fused options and residual.
    pub fn forward(&self, b: &mut B, x: &B::T, opts: ConvOpts, residual: Option<&B::T>) -> B::T {
        b.conv1d(x, &self.w, &self.b, self.spec, opts, residual)
    }
}

/// `same`-length conv of kernel `k` (odd), dilation `dil`.
pub fn same(ksize: usize, dil: usize) -> ConvSpec {
    ConvSpec { ksize, stride: 1, pad: dil * (ksize - 1) / 2, dil, up: 1 }
}

/// `ResConv1DBlock`: `y = x + conv2(ReLU(conv1(ReLU(x))))`, no norm, no dropout.
pub struct ResBlock<B: Backend> {
    conv1: Conv<B>,
    conv2: Conv<B>,
}

impl<B: Backend> ResBlock<B> {
    fn forward(&self, b: &mut B, x: &B::T) -> B::T {
        // Both ReLUs fuse into conv1 (on load and after the bias); the residual into conv2.
        let h = self.conv1.forward(b, x, ConvOpts { act: Act::Relu, x_relu: true }, None);
        self.conv2.forward(b, &h, ConvOpts::default(), Some(x))
    }
}

/// `Resnet1D`: `depth` residual blocks with dilations `dgr^i`, reversed (9, 3, 1).
pub struct Resnet1D<B: Backend> {
    blocks: Vec<ResBlock<B>>,
}

impl<B: Backend> Resnet1D<B> {
    /// Loads `{name}.model.{r}.conv{1,2}`.
    pub fn load(b: &mut B, n: &Names, cfg: &VqConfig, name: &str, width: usize) -> Result<Self> {
        let mut blocks = Vec::new();
        for (r, d) in cfg.dilations().into_iter().enumerate() {
            let state = n.shape(&format!("{name}.model.{r}.conv1.weight"))?.first().copied().unwrap_or(width);
            let conv1 = Conv::load(b, n, &format!("{name}.model.{r}.conv1"), state, width, same(3, d))?;
            let conv2 = Conv::load(b, n, &format!("{name}.model.{r}.conv2"), width, state, same(1, 1))?;
            blocks.push(ResBlock { conv1, conv2 });
        }
        Ok(Resnet1D { blocks })
    }

    /// Runs the blocks in order on `[batch, t, width]`.
    pub fn forward(&self, b: &mut B, x: &B::T) -> B::T {
        let mut x = x.clone();
        for blk in &self.blocks {
            x = blk.forward(b, &x);
        }
        x
    }
}

/// `encoder.model`: conv in + ReLU, `down_t` × [stride conv, Resnet1D], conv out.
pub struct EncoderTcn<B: Backend> {
    conv_in: Conv<B>,
    downs: Vec<(Conv<B>, Resnet1D<B>)>,
    conv_out: Conv<B>,
}

impl<B: Backend> EncoderTcn<B> {
    /// Loads `encoder.model.*` for `cfg`.
    pub fn load(b: &mut B, n: &Names, cfg: &VqConfig) -> Result<Self> {
        let w = cfg.width;
        let conv_in = Conv::load(b, n, "encoder.model.0", w, cfg.bpst_dim(), same(3, 1))?;
        let s = cfg.stride_t;
        let down = ConvSpec { ksize: 2 * s, stride: s, pad: s / 2, dil: 1, up: 1 };
        let mut downs = Vec::new();
        for i in 0..cfg.down_t {
            let conv = Conv::load(b, n, &format!("encoder.model.{}.0", i + 2), w, w, down)?;
            let res = Resnet1D::load(b, n, cfg, &format!("encoder.model.{}.1", i + 2), w)?;
            downs.push((conv, res));
        }
        let conv_out = Conv::load(b, n, &format!("encoder.model.{}", cfg.down_t + 2), cfg.code_dim, w, same(3, 1))?;
        Ok(EncoderTcn { conv_in, downs, conv_out })
    }

    /// `[batch, t, parts·d_model]` → `[batch, t', code_dim]`.
    pub fn forward(&self, b: &mut B, x: &B::T) -> B::T {
        let mut x = self.conv_in.forward(b, x, ConvOpts { act: Act::Relu, x_relu: false }, None);
        for (conv, res) in &self.downs {
            x = conv.forward(b, &x, ConvOpts::default(), None);
            x = res.forward(b, &x);
        }
        self.conv_out.forward(b, &x, ConvOpts::default(), None)
    }
}
