//! Nearest upsampling in time of `[batch, t, c]`.

/// Repeats every time step `factor` times.
pub fn upsample_nearest(x: &[f32], batch: usize, t_in: usize, c: usize, factor: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(x.len() * factor);
    for b in 0..batch {
        for t in 0..t_in * factor {
            let s = (b * t_in + t / factor) * c;
            out.extend_from_slice(&x[s..s + c]);
        }
    }
    out
}
