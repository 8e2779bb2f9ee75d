//! GRU as torch.nn.GRU computes it (gate order r, z, n; `n` applies `r` to the hidden
//! projection including its bias), over packed sequences (`pack_padded_sequence`): the step
//! kernel's twin [`gru_cell`] and a whole bidirectional layer in plain f64 loops, [`bigru`].

fn sigmoid(v: f64) -> f64 {
    1.0 / (1.0 + (-v).exp())
}

/// One step of one direction over a batch: `gi` `[batch, t_len, 3h]`, `gh` `[batch, 3h]`, `h`
/// `[batch, h]`; sequence `b` is updated at time `step` (or `lens[b] - 1 - step` with `reverse`)
/// while `step < lens[b]`, and carried unchanged after. See `shaders/gru.wgsl`.
#[allow(clippy::too_many_arguments)] // an op's operands and spec, as its kernel takes them
pub fn gru_cell(gi: &[f32], gh: &[f32], h: &[f32], lens: &[u32], batch: usize, t_len: usize, hidden: usize, step: usize, reverse: bool) -> Vec<f32> {
    let mut out = h.to_vec();
    for b in 0..batch {
        let len = (lens[b] as usize).min(t_len);
        if step >= len {
            continue;
        }
        let t = if reverse { len - 1 - step } else { step };
        let x = &gi[(b * t_len + t) * 3 * hidden..][..3 * hidden];
        let y = &gh[b * 3 * hidden..][..3 * hidden];
        for j in 0..hidden {
            let r = sigmoid(x[j] as f64 + y[j] as f64);
            let z = sigmoid(x[hidden + j] as f64 + y[hidden + j] as f64);
            let n = (x[2 * hidden + j] as f64 + r * y[2 * hidden + j] as f64).tanh();
            out[b * hidden + j] = ((1.0 - z) * n + z * h[b * hidden + j] as f64) as f32;
        }
    }
    out
}

/// One direction's parameters, PyTorch's layout: `w_ih` `[3h, input]`, `w_hh` `[3h, h]`, biases
/// `[3h]`, and the initial state `h0` `[h]` (the evaluator's learned `hidden`).
#[derive(Clone, Debug)]
pub struct GruWeights<'a> {
    pub w_ih: &'a [f32],
    pub w_hh: &'a [f32],
    pub b_ih: &'a [f32],
    pub b_hh: &'a [f32],
    pub h0: &'a [f32],
}

/// A bidirectional GRU layer over `x` `[batch, t_len, input]` with sequence `b` of `lens[b]`
/// steps, in f64: the last states of the forward and the reverse direction, concatenated per
/// sequence, `[batch, 2h]` (torch's `cat([h_n[0], h_n[1]], -1)`).
pub fn bigru(x: &[f32], batch: usize, t_len: usize, input: usize, hidden: usize, lens: &[usize], dirs: [&GruWeights; 2]) -> Vec<f32> {
    let mut out = vec![0f32; batch * 2 * hidden];
    let dot = |w: &[f32], row: usize, v: &[f64], n: usize| -> f64 { w[row * n..(row + 1) * n].iter().zip(v).map(|(&a, &b)| a as f64 * b).sum() };
    for b in 0..batch {
        let len = lens[b].min(t_len);
        for (d, wt) in dirs.iter().enumerate() {
            let mut h: Vec<f64> = wt.h0.iter().map(|&v| v as f64).collect();
            for s in 0..len {
                let t = if d == 1 { len - 1 - s } else { s };
                let xt: Vec<f64> = x[(b * t_len + t) * input..][..input].iter().map(|&v| v as f64).collect();
                let gate = |g: usize, j: usize| {
                    let row = g * hidden + j;
                    (dot(wt.w_ih, row, &xt, input) + wt.b_ih[row] as f64, dot(wt.w_hh, row, &h, hidden) + wt.b_hh[row] as f64)
                };
                let next: Vec<f64> = (0..hidden)
                    .map(|j| {
                        let (ir, hr) = gate(0, j);
                        let (iz, hz) = gate(1, j);
                        let (inn, hn) = gate(2, j);
                        let r = sigmoid(ir + hr);
                        let z = sigmoid(iz + hz);
                        let n = (inn + r * hn).tanh();
                        (1.0 - z) * n + z * h[j]
                    })
                    .collect();
                h = next;
            }
            for j in 0..hidden {
                out[b * 2 * hidden + d * hidden + j] = h[j] as f32;
            }
        }
    }
    out
}
