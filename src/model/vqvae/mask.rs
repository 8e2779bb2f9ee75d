//! The body-part attention mask of the spatial transformer (spec §2.1, official
//! `get_transformer_matrix`): which tokens each query token may attend to.

use crate::io::motion::Dataset;
use crate::Tensor;

/// The additive value for a barred key (the official −1e20; fine in f32).
pub const MASKED: f32 = -1e20;

/// The official body-part lists (joint-token indices; the last index is the contact token).
pub fn part_lists(dataset: Dataset) -> Vec<Vec<usize>> {
    match dataset {
        Dataset::HumanML3D => vec![
            vec![0, 2, 5, 8, 11],
            vec![0, 1, 4, 7, 10],
            vec![0, 3, 6, 9, 12, 15],
            vec![9, 14, 17, 19, 21, 22],
            vec![9, 13, 16, 18, 20, 22],
        ],
        Dataset::Kit => vec![
            vec![0, 11, 12, 13, 14, 15, 21],
            vec![0, 16, 17, 18, 19, 20, 21],
            vec![0, 1, 2, 3, 4],
            vec![3, 5, 6, 7],
            vec![3, 8, 9, 10],
        ],
    }
}

/// `allowed[q * n + k]` over the `n = parts.len() + tokens` sequence `[P0.., J0..]`:
/// 1. part token Pi sees the joints of part i;
/// 2. joint j sees joint k when they share a part;
/// 3. every row sees the root (J0) and the last token (contacts);
/// 4. part tokens are never keys except on the diagonal, which is always allowed.
pub fn allowed(parts: &[Vec<usize>], tokens: usize) -> Vec<bool> {
    let np = parts.len();
    let n = np + tokens;
    let mut a = vec![false; n * n];
    for (i, part) in parts.iter().enumerate() {
        for &j in part {
            a[i * n + np + j] = true;
            for &k in part {
                a[(np + j) * n + np + k] = true;
            }
        }
    }
    for q in 0..n {
        a[q * n + np] = true;
        a[q * n + np + tokens - 1] = true;
        a[q * n + q] = true;
    }
    a
}

/// The additive `[n, n]` mask: 0 where allowed, [`MASKED`] elsewhere.
pub fn additive_mask(parts: &[Vec<usize>], tokens: usize) -> Tensor {
    let n = parts.len() + tokens;
    let data = allowed(parts, tokens).into_iter().map(|ok| if ok { 0.0 } else { MASKED }).collect();
    Tensor { shape: vec![n, n], data }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The allowed-key lists printed from the official function (spec §2.1), transcribed.
    const T2M: &[(&str, &str)] = &[
        ("P0", "P0 J0 J2 J5 J8 J11 J22"),
        ("P1", "P1 J0 J1 J4 J7 J10 J22"),
        ("P2", "P2 J0 J3 J6 J9 J12 J15 J22"),
        ("P3", "P3 J0 J9 J14 J17 J19 J21 J22"),
        ("P4", "P4 J0 J9 J13 J16 J18 J20 J22"),
        ("J0", "J0..J12 J15 J22"),
        ("J1 J4 J7 J10", "J0 J1 J4 J7 J10 J22"),
        ("J2 J5 J8 J11", "J0 J2 J5 J8 J11 J22"),
        ("J3 J6 J12 J15", "J0 J3 J6 J9 J12 J15 J22"),
        ("J9", "J0 J3 J6 J9 J12 J13..J22"),
        ("J13 J16 J18 J20", "J0 J9 J13 J16 J18 J20 J22"),
        ("J14 J17 J19 J21", "J0 J9 J14 J17 J19 J21 J22"),
        ("J22", "J0 J9 J13 J14 J16..J22"),
    ];
    const KIT: &[(&str, &str)] = &[
        ("P0", "P0 J0 J11..J15 J21"),
        ("P1", "P1 J0 J16..J20 J21"),
        ("P2", "P2 J0 J1..J4 J21"),
        ("P3", "P3 J0 J3 J5 J6 J7 J21"),
        ("P4", "P4 J0 J3 J8 J9 J10 J21"),
        ("J0", "J0..J4 J11..J21"),
        ("J1 J2 J4", "J0..J4 J21"),
        ("J3", "J0..J10 J21"),
        ("J5..J7", "J0 J3 J5 J6 J7 J21"),
        ("J8..J10", "J0 J3 J8 J9 J10 J21"),
        ("J11..J15", "J0 J11..J15 J21"),
        ("J16..J20", "J0 J16..J20 J21"),
        ("J21", "J0 J11..J21"),
    ];

    /// `P3` → 3, `J4` → np + 4, `J1..J4` → four indices.
    fn expand(list: &str, np: usize) -> Vec<usize> {
        let one = |s: &str| -> usize {
            let v: usize = s[1..].parse().unwrap();
            if s.starts_with('P') { v } else { np + v }
        };
        list.split_whitespace()
            .flat_map(|tok| match tok.split_once("..") {
                Some((a, b)) => (one(a)..=one(b)).collect::<Vec<_>>(),
                None => vec![one(tok)],
            })
            .collect()
    }

    fn check(dataset: Dataset, tokens: usize, table: &[(&str, &str)]) {
        let parts = part_lists(dataset);
        let np = parts.len();
        let n = np + tokens;
        let got = allowed(&parts, tokens);
        let mut want = vec![false; n * n];
        let mut seen = vec![false; n];
        for (rows, keys) in table {
            for q in expand(rows, np) {
                assert!(!seen[q], "{dataset:?}: row {q} listed twice");
                seen[q] = true;
                for k in expand(keys, np) {
                    want[q * n + k] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s), "{dataset:?}: every row is listed");
        for q in 0..n {
            for k in 0..n {
                assert_eq!(got[q * n + k], want[q * n + k], "{dataset:?}: query {q}, key {k}");
            }
        }
        let m = additive_mask(&parts, tokens);
        assert_eq!(m.shape, vec![n, n]);
        assert!(m.data.iter().zip(&got).all(|(&v, &ok)| v == if ok { 0.0 } else { MASKED }));
    }

    #[test]
    fn humanml3d_mask_matches_the_official_lists() {
        check(Dataset::HumanML3D, 23, T2M);
    }

    #[test]
    fn kit_mask_matches_the_official_lists() {
        check(Dataset::Kit, 22, KIT);
    }
}
