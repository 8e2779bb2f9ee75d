//! y = act(x W^T + b) + residual, W as PyTorch stores it: [n, k].

use super::activation::activate;
use crate::ops::LinearOpts;

/// `x` is `[m, k]`, `w` is `[n, k]`, `bias` `[n]`, `residual` `[m, n]`; returns `[m, n]`.
#[allow(clippy::too_many_arguments)] // the op's operands and shape, as the GPU launcher takes them
pub fn linear(x: &[f32], m: usize, k: usize, w: &[f32], n: usize, bias: Option<&[f32]>, opts: LinearOpts, residual: Option<&[f32]>) -> Vec<f32> {
    assert_eq!(x.len(), m * k);
    assert_eq!(w.len(), n * k);
    let mut out = vec![0f32; m * n];
    let xr: Vec<f32> = if opts.x_relu { x.iter().map(|v| v.max(0.0)).collect() } else { x.to_vec() };
    for i in 0..m {
        let xi = &xr[i * k..(i + 1) * k];
        for j in 0..n {
            let wj = &w[j * k..(j + 1) * k];
            let mut acc = 0f32;
            for t in 0..k {
                acc += xi[t] * wj[t];
            }
            let mut v = activate(acc + bias.map_or(0.0, |b| b[j]), opts.act);
            if let Some(r) = residual {
                v += r[i * n + j];
            }
            out[i * n + j] = v;
        }
    }
    out
}
