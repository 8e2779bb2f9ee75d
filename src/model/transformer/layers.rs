//! Linear and LayerNorm parameters as the backend holds them, loaded by official key name.

use crate::backend::Backend;
use crate::io::weights::WeightStore;
use crate::ops::LinearOpts;
use crate::{Result, Tensor};

/// PyTorch's LayerNorm eps, used by every norm of the transformer.
pub const LN_EPS: f32 = 1e-5;

/// `x W^T + b` with `W` in PyTorch's `[out, in]` layout.
pub struct Linear<B: Backend> {
    pub w: B::W,
    pub b: Option<B::T>,
}

impl<B: Backend> Linear<B> {
    /// `{name}.weight` `[n, k]` and, if `bias`, `{name}.bias` `[n]`.
    pub fn load(b: &mut B, s: &WeightStore, name: &str, n: usize, k: usize, bias: bool) -> Result<Self> {
        let w = s.f32_shaped(&format!("{name}.weight"), &[n, k])?;
        let bt = if bias { Some(s.f32_shaped(&format!("{name}.bias"), &[n])?) } else { None };
        Self::from_tensors(b, name, &w, bt.as_ref())
    }

    /// Several `[n, k]` linears stacked into one `[parts * n, k]` matrix, so one dispatch
    /// computes all of them (fused Q|K|V, K|V).
    pub fn load_stacked(b: &mut B, s: &WeightStore, names: &[String], n: usize, k: usize) -> Result<Self> {
        let mut w = Vec::with_capacity(names.len() * n * k);
        let mut bias = Vec::with_capacity(names.len() * n);
        for name in names {
            w.extend(s.f32_shaped(&format!("{name}.weight"), &[n, k])?.data);
            bias.extend(s.f32_shaped(&format!("{name}.bias"), &[n])?.data);
        }
        let label = names.join("|");
        let w = Tensor::new(vec![names.len() * n, k], w)?;
        let bias = Tensor::new(vec![names.len() * n], bias)?;
        Self::from_tensors(b, &label, &w, Some(&bias))
    }

    fn from_tensors(b: &mut B, label: &str, w: &Tensor, bias: Option<&Tensor>) -> Result<Self> {
        let w = b.matrix(label, w)?;
        let bias = bias.map(|t| b.constant(&format!("{label}.bias"), t)).transpose()?;
        Ok(Linear { w, b: bias })
    }

    /// Records the layer with an optional activation and fused residual.
    pub fn forward(&self, b: &mut B, x: &B::T, opts: LinearOpts, residual: Option<&B::T>) -> B::T {
        b.linear(x, &self.w, self.b.as_ref(), opts, residual)
    }
}

/// LayerNorm with affine parameters.
pub struct LayerNorm<B: Backend> {
    pub gamma: B::T,
    pub beta: B::T,
}

impl<B: Backend> LayerNorm<B> {
    /// `{name}.weight` and `{name}.bias`, both `[dim]`.
    pub fn load(b: &mut B, s: &WeightStore, name: &str, dim: usize) -> Result<Self> {
        let g = s.f32_shaped(&format!("{name}.weight"), &[dim])?;
        let be = s.f32_shaped(&format!("{name}.bias"), &[dim])?;
        Ok(LayerNorm { gamma: b.constant(&format!("{name}.weight"), &g)?, beta: b.constant(&format!("{name}.bias"), &be)? })
    }

    /// Records the norm over the last dimension.
    pub fn forward(&self, b: &mut B, x: &B::T) -> B::T {
        b.layernorm(x, &self.gamma, &self.beta, LN_EPS)
    }
}

/// The two-layer MLP of every block: `Linear → GELU(erf) → Linear`, residual fused.
pub struct Mlp<B: Backend> {
    pub fc1: Linear<B>,
    pub fc2: Linear<B>,
}

impl<B: Backend> Mlp<B> {
    /// `{name}.0` `[hidden, dim]` and `{name}.2` `[dim, hidden]`.
    pub fn load(b: &mut B, s: &WeightStore, name: &str, dim: usize, hidden: usize) -> Result<Self> {
        Ok(Mlp {
            fc1: Linear::load(b, s, &format!("{name}.0"), hidden, dim, true)?,
            fc2: Linear::load(b, s, &format!("{name}.2"), dim, hidden, true)?,
        })
    }

    /// `residual + fc2(gelu(fc1(x)))`.
    pub fn forward(&self, b: &mut B, x: &B::T, residual: &B::T) -> B::T {
        let h = self.fc1.forward(b, x, LinearOpts { act: crate::ops::Act::Gelu, x_relu: false }, None);
        self.fc2.forward(b, &h, LinearOpts::default(), Some(residual))
    }
}
