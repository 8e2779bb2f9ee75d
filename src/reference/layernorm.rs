//! torch.nn.LayerNorm over the last dimension (biased variance, eps inside the sqrt).

/// `x` is `[rows, c]`.
pub fn layernorm(x: &[f32], rows: usize, c: usize, gamma: &[f32], beta: &[f32], eps: f32) -> Vec<f32> {
    let mut out = vec![0f32; rows * c];
    for r in 0..rows {
        let xr = &x[r * c..(r + 1) * c];
        let mean = xr.iter().map(|&v| v as f64).sum::<f64>() / c as f64;
        let var = xr.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / c as f64;
        let inv = 1.0 / (var + eps as f64).sqrt();
        for i in 0..c {
            out[r * c + i] = ((xr[i] as f64 - mean) * inv) as f32 * gamma[i] + beta[i];
        }
    }
    out
}
