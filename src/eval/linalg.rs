//! The dense f64 linear algebra FID needs: a symmetric eigen-decomposition (Householder
//! tridiagonalization, then the implicit QL algorithm, as EISPACK's `tred2`/`tql2`) and, from it,
//! the trace of the square root of a product of two covariance matrices.

/// A square row-major matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    /// Rows (= columns).
    pub n: usize,
    /// `n * n` values, row-major.
    pub data: Vec<f64>,
}

impl Matrix {
    /// The `n × n` zero matrix.
    pub fn zeros(n: usize) -> Self {
        Matrix { n, data: vec![0.0; n * n] }
    }

    /// Entry `(i, j)`.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.n + j]
    }

    /// `self · other`.
    pub fn mul(&self, other: &Matrix) -> Matrix {
        let n = self.n;
        let mut out = Matrix::zeros(n);
        for i in 0..n {
            let row = &mut out.data[i * n..(i + 1) * n];
            for k in 0..n {
                let a = self.data[i * n + k];
                if a == 0.0 {
                    continue;
                }
                for (o, &b) in row.iter_mut().zip(&other.data[k * n..(k + 1) * n]) {
                    *o += a * b;
                }
            }
        }
        out
    }

    /// `(A + Aᵀ) / 2`.
    pub fn symmetrized(&self) -> Matrix {
        let n = self.n;
        let mut out = self.clone();
        for i in 0..n {
            for j in 0..n {
                out.data[i * n + j] = 0.5 * (self.at(i, j) + self.at(j, i));
            }
        }
        out
    }

    /// The trace.
    pub fn trace(&self) -> f64 {
        (0..self.n).map(|i| self.at(i, i)).sum()
    }
}

/// Eigenvalues and eigenvectors of a symmetric matrix: `A = V diag(values) Vᵀ`, the eigenvectors
/// in the columns of `vectors`.
#[derive(Clone, Debug)]
pub struct SymmetricEigen {
    /// Eigenvalues (unordered).
    pub values: Vec<f64>,
    /// Orthonormal eigenvectors as columns.
    pub vectors: Matrix,
}

/// Most implicit QL iterations spent on one eigenvalue (it converges in 2 or 3).
const MAX_QL_ITERATIONS: usize = 64;

/// The eigen-decomposition of symmetric `a` (only its lower triangle is read); `None` if the QL
/// iteration does not converge (non-finite input).
pub fn symmetric_eigen(a: &Matrix) -> Option<SymmetricEigen> {
    let n = a.n;
    if n == 0 {
        return Some(SymmetricEigen { values: Vec::new(), vectors: Matrix::zeros(0) });
    }
    if a.data.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut v: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| a.at(i.max(j), i.min(j))).collect()).collect();
    let mut d = vec![0.0; n];
    let mut e = vec![0.0; n];
    tred2(&mut v, &mut d, &mut e);
    tql2(&mut v, &mut d, &mut e)?;
    let vectors = Matrix { n, data: v.into_iter().flatten().collect() };
    Some(SymmetricEigen { values: d, vectors })
}

/// Householder reduction of the symmetric `v` to tridiagonal form: diagonal `d`, sub-diagonal
/// `e[1..]`; `v` becomes the accumulated orthogonal transformation.
fn tred2(v: &mut [Vec<f64>], d: &mut [f64], e: &mut [f64]) {
    let n = d.len();
    d.copy_from_slice(&v[n - 1]);
    for i in (1..n).rev() {
        let scale: f64 = d[..i].iter().map(|x| x.abs()).sum();
        let mut h = 0.0;
        if scale == 0.0 {
            e[i] = d[i - 1];
            for j in 0..i {
                d[j] = v[i - 1][j];
                v[i][j] = 0.0;
                v[j][i] = 0.0;
            }
        } else {
            for dk in d[..i].iter_mut() {
                *dk /= scale;
                h += *dk * *dk;
            }
            let mut f = d[i - 1];
            let mut g = if f > 0.0 { -h.sqrt() } else { h.sqrt() };
            e[i] = scale * g;
            h -= f * g;
            d[i - 1] = f - g;
            e[..i].iter_mut().for_each(|x| *x = 0.0);
            for j in 0..i {
                f = d[j];
                v[j][i] = f;
                g = e[j] + v[j][j] * f;
                for k in j + 1..i {
                    g += v[k][j] * d[k];
                    e[k] += v[k][j] * f;
                }
                e[j] = g;
            }
            f = 0.0;
            for j in 0..i {
                e[j] /= h;
                f += e[j] * d[j];
            }
            let hh = f / (h + h);
            for j in 0..i {
                e[j] -= hh * d[j];
            }
            for j in 0..i {
                f = d[j];
                g = e[j];
                for k in j..i {
                    v[k][j] -= f * e[k] + g * d[k];
                }
                d[j] = v[i - 1][j];
                v[i][j] = 0.0;
            }
        }
        d[i] = h;
    }
    for i in 0..n - 1 {
        v[n - 1][i] = v[i][i];
        v[i][i] = 1.0;
        let h = d[i + 1];
        if h != 0.0 {
            for k in 0..=i {
                d[k] = v[k][i + 1] / h;
            }
            for j in 0..=i {
                let g: f64 = (0..=i).map(|k| v[k][i + 1] * v[k][j]).sum();
                for k in 0..=i {
                    v[k][j] -= g * d[k];
                }
            }
        }
        for row in v.iter_mut().take(i + 1) {
            row[i + 1] = 0.0;
        }
    }
    for j in 0..n {
        d[j] = v[n - 1][j];
        v[n - 1][j] = 0.0;
    }
    v[n - 1][n - 1] = 1.0;
    e[0] = 0.0;
}

/// The implicit QL algorithm on the tridiagonal `d`, `e` (from [`tred2`]), accumulating the
/// rotations into `v`: `d` becomes the eigenvalues, `v`'s columns the eigenvectors.
fn tql2(v: &mut [Vec<f64>], d: &mut [f64], e: &mut [f64]) -> Option<()> {
    let n = d.len();
    for i in 1..n {
        e[i - 1] = e[i];
    }
    e[n - 1] = 0.0;
    let mut f = 0.0;
    let mut tst1: f64 = 0.0;
    let eps = f64::EPSILON;
    for l in 0..n {
        tst1 = tst1.max(d[l].abs() + e[l].abs());
        let mut m = l;
        while m < n - 1 && e[m].abs() > eps * tst1 {
            m += 1;
        }
        if m > l {
            let mut iter = 0;
            loop {
                iter += 1;
                if iter > MAX_QL_ITERATIONS {
                    return None;
                }
                let mut g = d[l];
                let mut p = (d[l + 1] - g) / (2.0 * e[l]);
                let mut r = p.hypot(1.0);
                if p < 0.0 {
                    r = -r;
                }
                d[l] = e[l] / (p + r);
                d[l + 1] = e[l] * (p + r);
                let dl1 = d[l + 1];
                let mut h = g - d[l];
                for di in d[l + 2..].iter_mut() {
                    *di -= h;
                }
                f += h;
                p = d[m];
                let (mut c, mut c2, mut c3) = (1.0, 1.0, 1.0);
                let el1 = e[l + 1];
                let (mut s, mut s2) = (0.0, 0.0);
                for i in (l..m).rev() {
                    c3 = c2;
                    c2 = c;
                    s2 = s;
                    g = c * e[i];
                    h = c * p;
                    r = p.hypot(e[i]);
                    e[i + 1] = s * r;
                    s = e[i] / r;
                    c = p / r;
                    p = c * d[i] - s * g;
                    d[i + 1] = h + s * (c * g + s * d[i]);
                    for row in v.iter_mut() {
                        h = row[i + 1];
                        row[i + 1] = s * row[i] + c * h;
                        row[i] = c * row[i] - s * h;
                    }
                }
                p = -s * s2 * c3 * el1 * e[l] / dl1;
                e[l] = s * p;
                d[l] = c * p;
                if e[l].abs() <= eps * tst1 {
                    break;
                }
            }
        }
        d[l] += f;
        e[l] = 0.0;
    }
    Some(())
}

/// `tr(sqrtm(a · b))` for symmetric positive semi-definite `a` and `b`, real part: `a·b` is
/// similar to the symmetric `a^½ b a^½`, whose eigenvalues λ are those of `a·b`, so the trace
/// of the principal square root is `Σ √λ`; an eigenvalue below zero (rounding) contributes the
/// zero real part of its square root, as scipy's `sqrtm(...).real` does. `None` if the input is
/// not finite.
pub fn trace_sqrt_product(a: &Matrix, b: &Matrix) -> Option<f64> {
    let ea = symmetric_eigen(a)?;
    let n = a.n;
    // a^½ = V diag(√max(λ, 0)) Vᵀ.
    let mut scaled = ea.vectors.clone();
    for j in 0..n {
        let s = ea.values[j].max(0.0).sqrt();
        for i in 0..n {
            scaled.data[i * n + j] *= s;
        }
    }
    let mut root = Matrix::zeros(n);
    for i in 0..n {
        for j in 0..n {
            root.data[i * n + j] = (0..n).map(|k| scaled.at(i, k) * ea.vectors.at(j, k)).sum();
        }
    }
    let m = root.mul(b).mul(&root).symmetrized();
    let em = symmetric_eigen(&m)?;
    Some(em.values.iter().map(|&l| l.max(0.0).sqrt()).sum())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Rng;

    fn random_spd(n: usize, rank: usize, seed: u64) -> Matrix {
        let mut rng = Rng::new(seed);
        let x: Vec<f64> = (0..n * rank).map(|_| rng.range(-1.0, 1.0) as f64).collect();
        let mut m = Matrix::zeros(n);
        for i in 0..n {
            for j in 0..n {
                m.data[i * n + j] = (0..rank).map(|k| x[i * rank + k] * x[j * rank + k]).sum();
            }
        }
        m
    }

    #[test]
    fn eigen_reconstructs_and_is_orthonormal() {
        for (n, rank) in [(1, 1), (2, 2), (7, 7), (31, 40), (33, 5)] {
            let a = random_spd(n, rank, n as u64);
            let e = symmetric_eigen(&a).unwrap();
            let v = &e.vectors;
            for i in 0..n {
                for j in 0..n {
                    let back: f64 = (0..n).map(|k| v.at(i, k) * e.values[k] * v.at(j, k)).sum();
                    assert!((back - a.at(i, j)).abs() < 1e-10, "n {n}: A[{i},{j}]");
                    let dot: f64 = (0..n).map(|k| v.at(k, i) * v.at(k, j)).sum();
                    assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-10, "n {n}: VᵀV[{i},{j}]");
                }
            }
        }
    }

    #[test]
    fn trace_sqrt_of_commuting_diagonals() {
        // sqrtm(diag(a) diag(b)) = diag(√(ab)).
        let mut a = Matrix::zeros(3);
        let mut b = Matrix::zeros(3);
        for (i, (x, y)) in [(4.0, 9.0), (1.0, 0.25), (0.0, 5.0)].into_iter().enumerate() {
            a.data[i * 3 + i] = x;
            b.data[i * 3 + i] = y;
        }
        assert!((trace_sqrt_product(&a, &b).unwrap() - 6.5).abs() < 1e-12);
    }

    #[test]
    fn trace_sqrt_of_a_square() {
        // tr sqrtm(A A) = tr A for symmetric PSD A.
        let a = random_spd(12, 20, 3);
        assert!((trace_sqrt_product(&a, &a).unwrap() - a.trace()).abs() < 1e-9 * a.trace());
    }
}
