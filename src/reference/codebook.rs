//! Nearest codebook entry by squared distance, first index on ties (torch.min semantics).

/// `x` is `[rows, dim]`, `codebook` `[codes, dim]`; returns one id per row.
pub fn nearest_code(x: &[f32], rows: usize, dim: usize, codebook: &[f32], codes: usize) -> Vec<u32> {
    let cc: Vec<f32> = (0..codes).map(|k| codebook[k * dim..(k + 1) * dim].iter().map(|v| v * v).sum()).collect();
    (0..rows)
        .map(|r| {
            let xr = &x[r * dim..(r + 1) * dim];
            let xx: f32 = xr.iter().map(|v| v * v).sum();
            let mut best = (f32::INFINITY, 0u32);
            let mut finite = true;
            for k in 0..codes {
                let ck = &codebook[k * dim..(k + 1) * dim];
                let xc: f32 = xr.iter().zip(ck).map(|(a, b)| a * b).sum();
                let d = xx - 2.0 * xc + cc[k];
                finite &= d.is_finite();
                if d < best.0 {
                    best = (d, k as u32);
                }
            }
            // As the kernel: no nearest code to a distance that is NaN or infinite.
            if finite { best.1 } else { crate::ops::NON_FINITE_ID }
        })
        .collect()
}
