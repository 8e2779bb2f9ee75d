//! Finite-value checks: a NaN or infinity in a weight poisons every output silently (a NaN
//! logit row samples code 0 fifty times), so weights and feature statistics are scanned once
//! when a file is validated, and the first bad element is named.
//!
//! The scan tests exponent bits, a max over blocks that the compiler vectorises, and only
//! looks for the index inside a block that has a bad element: it costs about one memory pass.

use crate::io::weights::{DType, StoredTensor};

/// Elements per block of the scan (the inner loop has no early exit, so it vectorises).
const BLOCK: usize = 4096;

/// The first non-finite element of a float tensor: its flat index and its value (NaN or ±inf).
/// Integer tensors have none.
pub fn first_non_finite(t: &StoredTensor) -> Option<(usize, f32)> {
    let b = &t.bytes[..];
    match t.dtype {
        // Non-finite iff the exponent bits are all ones: |bits| >= the bits of +inf.
        DType::F32 => first_bad_u32(b, 0x7fff_ffff, 0x7f80_0000).map(|i| {
            let w = u32::from_le_bytes(b[4 * i..4 * i + 4].try_into().expect("4 bytes"));
            (i, f32::from_bits(w))
        }),
        DType::F16 => first_bad_u16(b, 0x7c00).map(|i| (i, half::f16::from_bits(u16_at(b, i)).to_f32())),
        DType::BF16 => first_bad_u16(b, 0x7f80).map(|i| (i, half::bf16::from_bits(u16_at(b, i)).to_f32())),
        DType::I32 | DType::I64 => None,
    }
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[2 * i], b[2 * i + 1]])
}

fn first_bad_u32(bytes: &[u8], abs: u32, inf: u32) -> Option<usize> {
    #[cfg(target_endian = "little")]
    if let Ok(words) = bytemuck::try_cast_slice::<u8, u32>(bytes) {
        return first_bad(words, |w| w & abs, inf);
    }
    // Unaligned (a tensor after an odd-sized one) or big-endian: the same test, per element.
    let words: Vec<u32> = bytes.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    first_bad(&words, |w| w & abs, inf)
}

fn first_bad_u16(bytes: &[u8], inf: u16) -> Option<usize> {
    #[cfg(target_endian = "little")]
    if let Ok(halves) = bytemuck::try_cast_slice::<u8, u16>(bytes) {
        return first_bad(halves, |h| h & 0x7fff, inf);
    }
    let halves: Vec<u16> = bytes.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
    first_bad(&halves, |h| h & 0x7fff, inf)
}

/// Index of the first `x` with `key(x) >= limit`.
fn first_bad<T: Copy, K: Ord + Copy + Default>(xs: &[T], key: impl Fn(T) -> K, limit: K) -> Option<usize> {
    xs.chunks(BLOCK).enumerate().find_map(|(b, c)| {
        let m = c.iter().fold(K::default(), |m, &x| m.max(key(x)));
        if m < limit {
            return None;
        }
        c.iter().position(|&x| key(x) >= limit).map(|i| b * BLOCK + i)
    })
}

/// A flat index as a multi-dimensional one, `[3, 17]` (row-major).
pub fn index(shape: &[usize], flat: usize) -> String {
    let mut rest = flat;
    let mut idx = vec![0usize; shape.len()];
    for (d, &n) in shape.iter().enumerate().rev() {
        if n > 0 {
            idx[d] = rest % n;
            rest /= n;
        }
    }
    format!("{idx:?}")
}

/// `nan`, `inf` or `-inf`.
pub fn name(v: f32) -> String {
    if v.is_nan() {
        "nan".into()
    } else {
        format!("{v}")
    }
}

/// What is wrong with a feature-statistics vector, if anything: a mean must be finite, a
/// standard deviation finite and > 0 (features are divided by it; a zero or negative one
/// gives infinite or mirrored features). E.g. `0 at [7] (a standard deviation must be finite
/// and > 0)`.
pub fn stats_problem(values: &[f32], shape: &[usize], is_std: bool) -> Option<String> {
    if is_std {
        let i = values.iter().position(|v| !(v.is_finite() && *v > 0.0))?;
        Some(format!("{} at {} (a standard deviation must be finite and > 0)", name(values[i]), index(shape, i)))
    } else {
        let i = values.iter().position(|v| !v.is_finite())?;
        Some(format!("{} at {} (a mean must be finite)", name(values[i]), index(shape, i)))
    }
}

/// Statistics read from a file of their own (`--mean`, `--std`): checked as soon as they are
/// read, so a bad value is blamed on that file and not on the motion it would corrupt.
pub fn check_stats_file(path: &std::path::Path, values: &[f32], shape: &[usize], is_std: bool) -> crate::Result<()> {
    match stats_problem(values, shape, is_std) {
        None => Ok(()),
        Some(m) => Err(crate::Error::format(path, format!("{} is {m}", if is_std { "std" } else { "mean" }))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_first_bad_element_of_every_float_dtype() {
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut v = vec![0.5f32; 3 * BLOCK + 7];
            v[2 * BLOCK + 3] = bad;
            v[2 * BLOCK + 9] = bad;
            let shape = [v.len()];
            for t in [StoredTensor::from_f32(&shape, &v), StoredTensor::from_f16(&shape, &v)] {
                let (i, got) = first_non_finite(&t).unwrap();
                assert_eq!(i, 2 * BLOCK + 3, "{:?}", t.dtype);
                assert_eq!(name(got), name(bad));
            }
            let bf: Vec<u8> = v.iter().flat_map(|x| half::bf16::from_f32(*x).to_bits().to_le_bytes()).collect();
            let t = StoredTensor { dtype: DType::BF16, shape: shape.to_vec(), bytes: bf.into() };
            assert_eq!(first_non_finite(&t).map(|p| p.0), Some(2 * BLOCK + 3));
        }
        // Largest finite values are not flagged; f16 overflow to inf is.
        let t = StoredTensor::from_f32(&[2], &[f32::MAX, -f32::MAX]);
        assert_eq!(first_non_finite(&t), None);
        assert_eq!(first_non_finite(&StoredTensor::from_f16(&[1], &[65504.0])), None);
        assert!(first_non_finite(&StoredTensor::from_f16(&[1], &[1e6])).is_some());
        // An unaligned f32 tensor takes the per-element path.
        let mut bytes = vec![0u8; 1];
        bytes.extend(1.0f32.to_le_bytes());
        bytes.extend(f32::NAN.to_le_bytes());
        assert_eq!(first_bad_u32(&bytes[1..], 0x7fff_ffff, 0x7f80_0000), Some(1));
        assert_eq!(first_bad_u16(&[0, 0, 0, 0x7c], 0x7c00), Some(1));
    }

    #[test]
    fn indices_and_statistics() {
        assert_eq!(index(&[64, 64], 3 * 64 + 17), "[3, 17]");
        assert_eq!(index(&[2, 3, 4], 23), "[1, 2, 3]");
        assert_eq!(index(&[], 0), "[]");
        let mut s = vec![1.0f32; 5];
        assert_eq!(stats_problem(&s, &[5], true), None);
        s[3] = 0.0;
        assert!(stats_problem(&s, &[5], true).unwrap().starts_with("0 at [3]"));
        s[3] = -2.0;
        assert!(stats_problem(&s, &[5], true).unwrap().starts_with("-2 at [3]"));
        assert_eq!(stats_problem(&s, &[5], false), None);
        s[1] = f32::NAN;
        assert!(stats_problem(&s, &[5], false).unwrap().starts_with("nan at [1]"));
    }
}
