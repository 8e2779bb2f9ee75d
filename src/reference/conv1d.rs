//! torch.nn.Conv1d on time-major activations, weights in PyTorch's [cout, cin, k] layout.

use super::activation::activate;
use crate::ops::{ConvOpts, ConvSpec};

/// `x` is `[batch, t_in, cin]`; returns `[batch, t_out, cout]`.
#[allow(clippy::too_many_arguments)] // an op's operands, views and spec, as its kernel takes them
pub fn conv1d(x: &[f32], batch: usize, t_in: usize, cin: usize, w: &[f32], cout: usize, bias: &[f32], spec: ConvSpec, opts: ConvOpts, residual: Option<&[f32]>) -> Vec<f32> {
    assert_eq!(x.len(), batch * t_in * cin);
    assert_eq!(w.len(), cout * cin * spec.ksize);
    let t_out = spec.t_out(t_in);
    let mut out = vec![0f32; batch * t_out * cout];
    let len = (t_in * spec.up) as isize;
    for b in 0..batch {
        for t in 0..t_out {
            for co in 0..cout {
                let mut acc = 0f32;
                for j in 0..spec.ksize {
                    let r = (t * spec.stride + j * spec.dil) as isize - spec.pad as isize;
                    if r < 0 || r >= len {
                        continue;
                    }
                    let src = r as usize / spec.up;
                    for ci in 0..cin {
                        let mut xv = x[(b * t_in + src) * cin + ci];
                        if opts.x_relu {
                            xv = xv.max(0.0);
                        }
                        acc += xv * w[(co * cin + ci) * spec.ksize + j];
                    }
                }
                let o = (b * t_out + t) * cout + co;
                let mut v = activate(acc + bias[co], opts.act);
                if let Some(r) = residual {
                    v += r[o];
                }
                out[o] = v;
            }
        }
    }
    out
}
