//! Embedding lookup (ids past the table clamp to the last row, like the kernel).

/// `table` is `[n, c]`; returns `[ids.len(), c]`.
pub fn embedding(table: &[f32], n: usize, c: usize, ids: &[u32]) -> Vec<f32> {
    let mut out = Vec::with_capacity(ids.len() * c);
    for &id in ids {
        let r = (id as usize).min(n - 1);
        out.extend_from_slice(&table[r * c..(r + 1) * c]);
    }
    out
}
