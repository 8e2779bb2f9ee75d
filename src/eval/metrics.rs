//! The official metric functions (`utils/eval_trans.py`), in f64 on the host: the Euclidean
//! distance matrix, R-precision and matching score within a batch, FID, Diversity,
//! MultiModality, and the mean with its 95% confidence interval over repetitions. Embeddings are
//! row-major `[n, d]` slices.

use super::linalg::{trace_sqrt_product, Matrix};
use crate::{Error, Result, Rng};

/// `dist[i, j] = ‖a_i − b_j‖` computed as the official `euclidean_distance_matrix` does:
/// `sqrt(−2 a·b + ‖a‖² + ‖b‖²)` (a tiny negative sum from rounding gives NaN there too).
pub fn euclidean_distance_matrix(a: &[f64], b: &[f64], d: usize) -> Vec<f64> {
    let (n1, n2) = (a.len() / d, b.len() / d);
    let sq = |x: &[f64]| -> f64 { x.iter().map(|v| v * v).sum() };
    let mut out = Vec::with_capacity(n1 * n2);
    for i in 0..n1 {
        let ai = &a[i * d..(i + 1) * d];
        let d2 = sq(ai);
        for j in 0..n2 {
            let bj = &b[j * d..(j + 1) * d];
            let dot: f64 = ai.iter().zip(bj).map(|(x, y)| x * y).sum();
            out.push((-2.0 * dot + d2 + sq(bj)).sqrt());
        }
    }
    out
}

/// `np.sort`'s order: NaN (of either sign, as `sqrt` of a negative gives) after every number.
fn nan_last(a: f64, b: f64) -> std::cmp::Ordering {
    match (a.is_nan(), b.is_nan()) {
        (true, true) => std::cmp::Ordering::Equal,
        (true, false) => std::cmp::Ordering::Greater,
        (false, true) => std::cmp::Ordering::Less,
        (false, false) => a.partial_cmp(&b).expect("not NaN"),
    }
}

/// R-precision of one batch (`calculate_R_precision(..., top_k, sum_all=True)`): how many rows
/// have their own motion among the k nearest, for k = 1..=top_k (cumulative), and the matching
/// score sum (the trace of the distance matrix). Rows are ranked as `np.argsort` ranks them
/// (NaN last; ties keep index order).
pub fn r_precision(text: &[f64], motion: &[f64], d: usize, top_k: usize) -> (Vec<usize>, f64) {
    let n = text.len() / d;
    let dist = euclidean_distance_matrix(text, motion, d);
    let matching: f64 = (0..n).map(|i| dist[i * n + i]).sum();
    let mut counts = vec![0usize; top_k];
    for i in 0..n {
        let row = &dist[i * n..(i + 1) * n];
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&x, &y| nan_last(row[x], row[y]).then(x.cmp(&y)));
        if let Some(rank) = order.iter().position(|&j| j == i) {
            for c in counts.iter_mut().skip(rank) {
                *c += 1;
            }
        }
    }
    (counts, matching)
}

/// Mean and covariance (`np.mean(axis=0)`, `np.cov(rowvar=False)`: unbiased, n − 1) of `[n, d]`.
pub fn activation_statistics(x: &[f64], d: usize) -> Result<(Vec<f64>, Matrix)> {
    let n = x.len() / d;
    if n < 2 {
        return Err(Error::invalid(format!("FID needs at least 2 embeddings per set, got {n}")));
    }
    let mut mu = vec![0.0; d];
    for row in x.chunks_exact(d) {
        for (m, v) in mu.iter_mut().zip(row) {
            *m += v;
        }
    }
    mu.iter_mut().for_each(|m| *m /= n as f64);
    let mut cov = Matrix::zeros(d);
    let mut c = vec![0.0; d];
    for row in x.chunks_exact(d) {
        for k in 0..d {
            c[k] = row[k] - mu[k];
        }
        for i in 0..d {
            let ci = c[i];
            for (o, &cj) in cov.data[i * d..(i + 1) * d].iter_mut().zip(&c) {
                *o += ci * cj;
            }
        }
    }
    cov.data.iter_mut().for_each(|v| *v /= (n - 1) as f64);
    Ok((mu, cov))
}

/// Offset added to both covariances' diagonals when the first square root is not finite
/// (`calculate_frechet_distance`'s `eps`).
pub const FID_EPS: f64 = 1e-6;

/// `‖μ1 − μ2‖² + tr(Σ1 + Σ2 − 2 sqrtm(Σ1 Σ2))`, the square root's real part, retrying with
/// [`FID_EPS`] on both diagonals when it is not finite (`calculate_frechet_distance`).
pub fn frechet_distance(mu1: &[f64], s1: &Matrix, mu2: &[f64], s2: &Matrix) -> Result<f64> {
    if mu1.len() != mu2.len() || s1.n != s2.n || s1.n != mu1.len() {
        return Err(Error::invalid(format!("FID: statistics of {} and {} dimensions", mu1.len(), mu2.len())));
    }
    let diff: f64 = mu1.iter().zip(mu2).map(|(a, b)| (a - b) * (a - b)).sum();
    let tr = match trace_sqrt_product(s1, s2).filter(|t| t.is_finite()) {
        Some(t) => Some(t),
        None => {
            let offset = |s: &Matrix| {
                let mut s = s.clone();
                for i in 0..s.n {
                    s.data[i * s.n + i] += FID_EPS;
                }
                s
            };
            trace_sqrt_product(&offset(s1), &offset(s2))
        }
    };
    let fid = tr.map(|t| diff + s1.trace() + s2.trace() - 2.0 * t).filter(|f| f.is_finite());
    fid.ok_or_else(|| Error::invalid("FID is not finite: the embeddings hold NaN or infinite values"))
}

/// FID between two embedding sets `[n1, d]` and `[n2, d]`.
pub fn fid(a: &[f64], b: &[f64], d: usize) -> Result<f64> {
    let (mu1, s1) = activation_statistics(a, d)?;
    let (mu2, s2) = activation_statistics(b, d)?;
    frechet_distance(&mu1, &s1, &mu2, &s2)
}

/// `k` distinct indices below `n` in random order (`np.random.choice(n, k, replace=False)`).
pub fn choice_without_replacement(n: usize, k: usize, rng: &mut Rng) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..k.min(n) {
        let j = i + rng.below(n - i);
        idx.swap(i, j);
    }
    idx.truncate(k.min(n));
    idx
}

/// The official number of Diversity pairs for `n` embeddings: 300 if n > 300, else 100 (it must
/// be below n).
pub fn diversity_times(n: usize) -> usize {
    if n > 300 {
        300
    } else {
        100
    }
}

/// Diversity for given index pairs: the mean distance between rows `first[i]` and `second[i]`.
pub fn diversity_with_pairs(x: &[f64], d: usize, first: &[usize], second: &[usize]) -> f64 {
    let dist = |i: usize, j: usize| -> f64 { x[i * d..(i + 1) * d].iter().zip(&x[j * d..(j + 1) * d]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt() };
    first.iter().zip(second).map(|(&i, &j)| dist(i, j)).sum::<f64>() / first.len() as f64
}

/// `calculate_diversity(x, times)`: two independent draws of `times` distinct rows, the mean
/// distance between paired rows. `None` unless there are more than `times` rows (the official
/// function asserts so).
pub fn diversity(x: &[f64], d: usize, times: usize, rng: &mut Rng) -> Option<f64> {
    let n = x.len() / d;
    if n <= times || times == 0 {
        return None;
    }
    let first = choice_without_replacement(n, times, rng);
    let second = choice_without_replacement(n, times, rng);
    Some(diversity_with_pairs(x, d, &first, &second))
}

/// `calculate_multimodality(x, times)` on `[n, per, d]` (per generations per text): the same two
/// draws of `times` distinct generation indices for every text, the mean distance over texts
/// and pairs. `None` unless `per > times`.
pub fn multimodality(x: &[f64], per: usize, d: usize, times: usize, rng: &mut Rng) -> Option<f64> {
    if per <= times || times == 0 || x.is_empty() {
        return None;
    }
    let n = x.len() / (per * d);
    let first = choice_without_replacement(per, times, rng);
    let second = choice_without_replacement(per, times, rng);
    let mut sum = 0.0;
    for t in 0..n {
        let base = t * per * d;
        for (&i, &j) in first.iter().zip(&second) {
            let (a, b) = (&x[base + i * d..base + (i + 1) * d], &x[base + j * d..base + (j + 1) * d]);
            sum += a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
        }
    }
    Some(sum / (n * times) as f64)
}

/// Mean and 95% confidence half-width over repetitions: `1.96 · std / √n` with the population
/// std (`np.std`), as the official scripts report.
pub fn mean_ci(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    (mean, 1.96 * var.sqrt() / n.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r_precision_counts_own_rank() {
        // Texts 0 and 1 are nearest their own motions; text 2's own motion is third nearest.
        let t = [0.0, 0.0, 10.0, 0.0, 5.0, 0.0];
        let m = [0.0, 0.1, 10.0, 0.1, -1.0, 0.0];
        let (c, s) = r_precision(&t, &m, 2, 3);
        assert_eq!(c, vec![2, 2, 3]);
        assert!((s - (0.1 + 0.1 + 6.0)).abs() < 1e-12);
    }

    #[test]
    fn nan_distances_rank_last() {
        // sqrt of a negative rounding residue is a NaN with the sign bit set: still last.
        let neg_nan = (-1e-18f64).sqrt();
        assert!(neg_nan.is_nan());
        let mut v = [2.0, neg_nan, 1.0, f64::NAN, 0.5];
        v.sort_by(|a, b| nan_last(*a, *b));
        assert_eq!(&v[..3], &[0.5, 1.0, 2.0]);
        assert!(v[3].is_nan() && v[4].is_nan());
    }

    #[test]
    fn covariance_is_unbiased() {
        let (mu, cov) = activation_statistics(&[1.0, 2.0, 3.0, 6.0], 2).unwrap();
        assert_eq!(mu, vec![2.0, 4.0]);
        assert_eq!(cov.data, vec![2.0, 4.0, 4.0, 8.0]);
    }

    #[test]
    fn fid_of_a_set_with_itself_is_zero() {
        let mut rng = Rng::new(1);
        let x: Vec<f64> = (0..50 * 4).map(|_| rng.range(-1.0, 1.0) as f64).collect();
        assert!(fid(&x, &x, 4).unwrap().abs() < 1e-9);
    }

    #[test]
    fn mean_ci_uses_population_std() {
        let (m, ci) = mean_ci(&[1.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((ci - 1.96 / 2f64.sqrt()).abs() < 1e-12);
    }
}
