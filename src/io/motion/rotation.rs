//! Small f64 rotation algebra shared by the rig solver and the BVH writer: the least-squares
//! rotation between two point sets (Horn's quaternion method), shortest arcs, and the rotation
//! that stands a measured group of bones in a template's rest orientation.

use glam::{DMat3, DQuat, DVec3};

/// Eigen-decomposition of a symmetric 4×4 matrix by cyclic Jacobi rotations.
/// Returns (eigenvalues, eigenvectors as columns `v[row][col]`).
#[allow(clippy::needless_range_loop)] // matrix algebra reads clearest with row and column indices
fn jacobi4(mut a: [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..64 {
        let mut off = 0.0;
        for i in 0..4 {
            for j in i + 1..4 {
                off += a[i][j] * a[i][j];
            }
        }
        let scale: f64 = (0..4).map(|i| a[i][i] * a[i][i]).sum::<f64>() + off;
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for p in 0..4 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..4 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

/// The rotation `q` minimising `Σ |q·src_i − dst_i|²` (Horn 1987, closed form by quaternions).
/// Pairs with a zero vector are ignored; with no usable pair the identity is returned.
#[allow(clippy::needless_range_loop)] // matrix algebra reads clearest with row and column indices
pub(crate) fn fit_rotation(src: &[DVec3], dst: &[DVec3]) -> DQuat {
    let mut s = [[0.0f64; 3]; 3]; // s[i][j] = Σ src_i · dst_j
    for (a, b) in src.iter().zip(dst) {
        let (a, b) = (a.to_array(), b.to_array());
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] += a[i] * b[j];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    if n.iter().flatten().all(|&x| x == 0.0) {
        return DQuat::IDENTITY;
    }
    let (vals, vecs) = jacobi4(n);
    let mut best = 0;
    for i in 1..4 {
        if vals[i] > vals[best] {
            best = i;
        }
    }
    let q = DQuat::from_xyzw(vecs[1][best], vecs[2][best], vecs[3][best], vecs[0][best]);
    let q = q.normalize();
    if q.w < 0.0 {
        -q
    } else {
        q
    }
}

/// Shortest-arc rotation taking the direction of `a` to the direction of `b` (identity when
/// either is zero).
pub(crate) fn swing(a: DVec3, b: DVec3) -> DQuat {
    let (la, lb) = (a.length(), b.length());
    if la < 1e-12 || lb < 1e-12 {
        return DQuat::IDENTITY;
    }
    DQuat::from_rotation_arc(a / la, b / lb)
}

/// Orthonormal frame (columns) whose first axis is along `a` and whose second lies in the plane
/// of `a` and `b`, on `b`'s side. `None` when degenerate.
fn frame2(a: DVec3, b: DVec3) -> Option<DMat3> {
    let x = a.try_normalize()?;
    let y = (b - x * b.dot(x)).try_normalize()?;
    Some(DMat3::from_cols(x, y, x.cross(y)))
}

/// The rotation that turns a measured rigid group of child offsets (`shape`) into the rest pose
/// given by the template directions `dirs`: if two children point in opposite template
/// directions (left/right hips or collars), the line between them goes exactly onto the template
/// line and the remaining children's mean is turned into the plane it belongs in (so a standing
/// pose has a level pelvis). Otherwise the least-squares fit to the template.
pub(crate) fn anchor_rotation(shape: &[DVec3], dirs: &[DVec3]) -> DQuat {
    let n = shape.len();
    for i in 0..n {
        for k in 0..n {
            if i == k || dirs[i].dot(dirs[k]) > -0.999 {
                continue;
            }
            let others: Vec<usize> = (0..n).filter(|&o| o != i && o != k).collect();
            if others.is_empty() {
                break;
            }
            let sd: DVec3 = others.iter().map(|&o| shape[o]).sum();
            let st: DVec3 = others.iter().map(|&o| dirs[o]).sum();
            if let (Some(fd), Some(ft)) = (
                frame2(shape[i] - shape[k], sd),
                frame2(dirs[i] - dirs[k], st),
            ) {
                return DQuat::from_mat3(&(ft * fd.transpose())).normalize();
            }
        }
    }
    fit_rotation(shape, dirs)
}

/// A random unit quaternion (tests here and in bvh.rs).
#[cfg(test)]
pub(super) fn rand_quat(rng: &mut crate::tensor::Rng) -> DQuat {
    DQuat::from_xyzw(rng.range(-1.0, 1.0) as f64, rng.range(-1.0, 1.0) as f64, rng.range(-1.0, 1.0) as f64, rng.range(-1.0, 1.0) as f64).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensor::Rng;

    #[test]
    fn horn_fit_recovers_rotation() {
        let mut rng = Rng::new(3);
        for n in [2usize, 3, 5] {
            for _ in 0..200 {
                let q = rand_quat(&mut rng);
                let src: Vec<DVec3> = (0..n)
                    .map(|_| {
                        DVec3::new(
                            rng.range(-1.0, 1.0) as f64,
                            rng.range(-1.0, 1.0) as f64,
                            rng.range(-1.0, 1.0) as f64,
                        )
                    })
                    .collect();
                let dst: Vec<DVec3> = src.iter().map(|v| q * *v).collect();
                let f = fit_rotation(&src, &dst);
                assert!(f.dot(q).abs() > 1.0 - 1e-9, "n={n}: {q:?} vs {f:?}");
            }
        }
    }
}
