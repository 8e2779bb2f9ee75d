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
}
