//! Row-wise softmax.

/// `x` is `[rows, c]`.
pub fn softmax(x: &[f32], rows: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; rows * c];
    for r in 0..rows {
        let xr = &x[r * c..(r + 1) * c];
        let m = xr.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let s: f32 = xr.iter().map(|&v| (v - m).exp()).sum();
        for i in 0..c {
            out[r * c + i] = (xr[i] - m).exp() / s;
        }
    }
    out
}
