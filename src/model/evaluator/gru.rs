//! A bidirectional single-layer `nn.GRU` (batch first) with a learned initial state, run over
//! packed sequences: the input projections of both directions for every step in one linear
//! each, then per step one hidden projection (a linear) and one [`Backend::gru_cell`] per
//! direction. Only the last states are kept (what the evaluator's encoders use).

use crate::backend::Backend;
use crate::io::weights::WeightStore;
use crate::ops::LinearOpts;
use crate::{Error, Result, Tensor};

/// One direction's parameters on the backend.
struct Direction<B: Backend> {
    w_ih: B::W,
    b_ih: B::T,
    w_hh: B::W,
    b_hh: B::T,
    /// The learned initial state `[hidden]`.
    h0: Vec<f32>,
}

/// `gru.*` and `hidden` of an evaluator encoder.
pub struct BiGru<B: Backend> {
    dirs: [Direction<B>; 2],
    /// Input features.
    pub input: usize,
    /// Hidden size per direction.
    pub hidden: usize,
}

impl<B: Backend> BiGru<B> {
    /// Loads `{prefix}gru.{weight,bias}_{ih,hh}_l0[_reverse]` and `{prefix}hidden` `[2, 1, h]`,
    /// with `hidden` and `input` read from the shapes.
    pub fn load(b: &mut B, s: &WeightStore, prefix: &str) -> Result<Self> {
        let name = |n: &str| format!("{prefix}{n}");
        let shape = |n: &str| s.shape(&name(n)).map(<[usize]>::to_vec).ok_or_else(|| Error::format(&s.path, format!("missing tensor `{}`", name(n))));
        let w = shape("gru.weight_hh_l0")?;
        if w.len() != 2 || w[0] != 3 * w[1] {
            return Err(Error::Shape { name: name("gru.weight_hh_l0"), expected: "[3 hidden, hidden]".into(), got: format!("{w:?} (in {})", s.path.display()) });
        }
        let hidden = w[1];
        let wi = shape("gru.weight_ih_l0")?;
        if wi.len() != 2 || wi[0] != 3 * hidden {
            return Err(Error::Shape { name: name("gru.weight_ih_l0"), expected: format!("[{}, input]", 3 * hidden), got: format!("{wi:?} (in {})", s.path.display()) });
        }
        let input = wi[1];
        let h0 = s.f32_shaped(&name("hidden"), &[2, 1, hidden])?;
        let mut load = |d: usize| -> Result<Direction<B>> {
            let sfx = if d == 0 { "" } else { "_reverse" };
            let t = |n: &str, shape: &[usize]| s.f32_shaped(&name(&format!("gru.{n}_l0{sfx}")), shape);
            let label = |n: &str| name(&format!("gru.{n}_l0{sfx}"));
            Ok(Direction {
                w_ih: b.matrix(&label("weight_ih"), &t("weight_ih", &[3 * hidden, input])?)?,
                b_ih: b.constant(&label("bias_ih"), &t("bias_ih", &[3 * hidden])?)?,
                w_hh: b.matrix(&label("weight_hh"), &t("weight_hh", &[3 * hidden, hidden])?)?,
                b_hh: b.constant(&label("bias_hh"), &t("bias_hh", &[3 * hidden])?)?,
                h0: h0.data[d * hidden..(d + 1) * hidden].to_vec(),
            })
        };
        let dirs = [load(0)?, load(1)?];
        Ok(BiGru { dirs, input, hidden })
    }

    /// Records the layer over `x` `[batch, t, input]`, sequence `i` of `lens[i]` steps (1 to
    /// `t`, any order: `enforce_sorted=False` gives the same states): the last forward and
    /// reverse states, `[batch, hidden]` each.
    pub fn forward(&self, b: &mut B, x: &B::T, lens: &[usize]) -> Result<[B::T; 2]> {
        let shape = b.shape(x);
        let (batch, t_len) = (shape[0], shape[1]);
        if shape.len() != 3 || shape[2] != self.input || lens.len() != batch {
            return Err(Error::invalid(format!("GRU input: expected [{batch}, t, {}] with {batch} lengths, got {shape:?} and {} lengths", self.input, lens.len())));
        }
        if let Some((i, &l)) = lens.iter().enumerate().find(|(_, &l)| l == 0 || l > t_len) {
            return Err(Error::invalid(format!("GRU input: sequence {i} has length {l}, outside 1..={t_len}")));
        }
        let ids: Vec<u32> = lens.iter().map(|&l| l as u32).collect();
        let lens_t = b.input_ids(&ids);
        let gi: Vec<B::T> = self.dirs.iter().map(|d| b.linear(x, &d.w_ih, Some(&d.b_ih), LinearOpts::default(), None)).collect();
        let mut h: Vec<B::T> = self
            .dirs
            .iter()
            .map(|d| {
                let data: Vec<f32> = (0..batch).flat_map(|_| d.h0.iter().copied()).collect();
                b.input(&Tensor { shape: vec![batch, self.hidden], data })
            })
            .collect();
        let steps = lens.iter().copied().max().unwrap_or(0);
        for step in 0..steps {
            for (k, d) in self.dirs.iter().enumerate() {
                let gh = b.linear(&h[k], &d.w_hh, Some(&d.b_hh), LinearOpts::default(), None);
                h[k] = b.gru_cell(&gi[k], &gh, &h[k], &lens_t, step, k == 1);
            }
        }
        let back = h.pop().expect("two directions");
        let fwd = h.pop().expect("two directions");
        Ok([fwd, back])
    }
}
