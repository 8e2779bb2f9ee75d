//! Token sampling, step for step the arithmetic of `shaders/sample.wgsl`, so the CPU and the GPU
//! draw the same id for the same seed and logits.

use crate::ops::{RowDraw, SampleSpec};

fn pcg(x: u32) -> u32 {
    let s = x.wrapping_mul(747796405).wrapping_add(2891336453);
    let w = ((s >> ((s >> 28) + 4)) ^ s).wrapping_mul(277803737);
    (w >> 22) ^ w
}

/// The uniform draw in [0, 1) of `draw` at `step`.
pub fn uniform01(draw: &RowDraw, step: u32) -> f32 {
    let (lo, hi) = (draw.seed as u32, (draw.seed >> 32) as u32);
    let h = pcg(lo ^ pcg(hi ^ pcg(step ^ pcg(draw.stream))));
    (h >> 8) as f32 * (1.0 / 16777216.0)
}

const NEG: f32 = -3.4e38;

/// One id per row of `logits` (`[rows, vocab]`), row r drawn by `spec.rows[r]`.
pub fn sample(logits: &[f32], rows: usize, vocab: usize, spec: &SampleSpec) -> Vec<u32> {
    assert!(spec.rows.len() >= rows, "sample: {rows} rows but {} draws", spec.rows.len());
    (0..rows)
        .map(|row| {
            let d = &spec.rows[row];
            // As the kernel: 1/T computed once (1 for greedy), END masked below the minimum.
            let inv_t = if d.greedy { 1.0 } else { 1.0 / d.temperature };
            let mask = spec.mask_id.filter(|_| spec.step < d.min_tokens);
            let l = |i: usize| if Some(i as u32) == mask { NEG } else { logits[row * vocab + i] * inv_t };
            // A NaN or +inf anywhere in the row (the kernel tests the bits the same way).
            if logits[row * vocab..(row + 1) * vocab].iter().any(|v| v.is_nan() || *v == f32::INFINITY) {
                return crate::ops::NON_FINITE_ID;
            }
            let (mut mx, mut arg) = (NEG, 0usize);
            for i in 0..vocab {
                if l(i) > mx {
                    mx = l(i);
                    arg = i;
                }
            }
            if d.greedy {
                return arg as u32;
            }
            // The k-th largest logit (the kernel finds the same value by bisection).
            let mut thr = NEG;
            if d.top_k > 0 && d.top_k < vocab {
                let mut sorted: Vec<f32> = (0..vocab).map(l).collect();
                sorted.sort_by(|a, b| b.total_cmp(a));
                thr = sorted[d.top_k - 1];
            }
            let keep = |i: usize| l(i) >= thr && l(i) > NEG;
            let total: f32 = (0..vocab).filter(|&i| keep(i)).map(|i| (l(i) - mx).exp()).sum();
            let target = uniform01(d, spec.step) * total;
            let mut cum = 0f32;
            for i in 0..vocab {
                if keep(i) {
                    cum += (l(i) - mx).exp();
                    if cum > target {
                        return i as u32;
                    }
                }
            }
            arg as u32
        })
        .collect()
}
