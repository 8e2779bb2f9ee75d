//! `out[i] = alpha a[i] + beta b[i % b.len()]`.

/// Scaled sum with `b` broadcast over the leading dimensions.
pub fn axpby(a: &[f32], b: &[f32], alpha: f32, beta: f32) -> Vec<f32> {
    a.iter().enumerate().map(|(i, &x)| alpha * x + beta * b[i % b.len()]).collect()
}
