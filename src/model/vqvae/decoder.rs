//! The decoder (spec §2.4, unchanged from T2M-GPT): conv + ReLU, `down_t` × [Resnet1D, ×2
//! nearest upsample, conv], conv + ReLU, conv to the feature channels.

use super::config::{Names, VqConfig};
use super::tcn::{same, Conv, Resnet1D};
use crate::backend::Backend;
use crate::ops::{Act, ConvOpts, ConvSpec};
use crate::Result;

/// The official `nn.Upsample(scale_factor=2)` is fixed at 2 whatever `stride_t` is.
pub const UPSAMPLE: usize = 2;

/// `decoder.model`.
pub struct Decoder<B: Backend> {
    conv_in: Conv<B>,
    ups: Vec<(Resnet1D<B>, Conv<B>)>,
    conv_mid: Conv<B>,
    conv_out: Conv<B>,
}

/// What [`Decoder::forward_staged`] calls between stages: `(backend, stage, stream) -> stream`.
pub type Between<'a, B> = dyn FnMut(&mut B, usize, <B as Backend>::T) -> crate::Result<<B as Backend>::T> + 'a;

impl<B: Backend> Decoder<B> {
    /// Loads `decoder.model.*` for `cfg`.
    pub fn load(b: &mut B, n: &Names, cfg: &VqConfig) -> Result<Self> {
        let w = cfg.width;
        let conv_in = Conv::load(b, n, "decoder.model.0", w, cfg.code_dim, same(3, 1))?;
        // The upsample fuses into the conv after it (`up` reads input row r / 2).
        let up_conv = ConvSpec { up: UPSAMPLE, ..same(3, 1) };
        let mut ups = Vec::new();
        for i in 0..cfg.down_t {
            let res = Resnet1D::load(b, n, cfg, &format!("decoder.model.{}.0", i + 2), w)?;
            let conv = Conv::load(b, n, &format!("decoder.model.{}.2", i + 2), w, w, up_conv)?;
            ups.push((res, conv));
        }
        let conv_mid = Conv::load(b, n, &format!("decoder.model.{}", cfg.down_t + 2), w, w, same(3, 1))?;
        let conv_out = Conv::load(b, n, &format!("decoder.model.{}", cfg.down_t + 4), cfg.channels, w, same(3, 1))?;
        Ok(Decoder { conv_in, ups, conv_mid, conv_out })
    }

    /// `[batch, L, code_dim]` latents → `[batch, 2^down_t · L, channels]` normalised features.
    pub fn forward(&self, b: &mut B, z: &B::T) -> B::T {
        let relu = ConvOpts { act: Act::Relu, x_relu: false };
        let mut x = self.conv_in.forward(b, z, relu, None);
        for (res, conv) in &self.ups {
            x = res.forward(b, &x);
            x = conv.forward(b, &x, ConvOpts::default(), None);
        }
        x = self.conv_mid.forward(b, &x, relu, None);
        self.conv_out.forward(b, &x, ConvOpts::default(), None)
    }

    /// Stages of [`Decoder::forward_staged`]: the input conv, each upsampling block, the rest.
    pub fn stages(&self) -> usize {
        self.ups.len() + 2
    }

    /// [`Decoder::forward`] with `between(stage, x)` called on the stream after each stage but
    /// the last (it may read it back and stop, or hand it on).
    pub fn forward_staged(&self, b: &mut B, z: &B::T, between: &mut Between<'_, B>) -> crate::Result<B::T> {
        let relu = ConvOpts { act: Act::Relu, x_relu: false };
        let mut x = self.conv_in.forward(b, z, relu, None);
        x = between(b, 0, x)?;
        for (k, (res, conv)) in self.ups.iter().enumerate() {
            x = res.forward(b, &x);
            x = conv.forward(b, &x, ConvOpts::default(), None);
            x = between(b, k + 1, x)?;
        }
        x = self.conv_mid.forward(b, &x, relu, None);
        Ok(self.conv_out.forward(b, &x, ConvOpts::default(), None))
    }
}
