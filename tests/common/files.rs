//! Input files built by the test crates (included with `#[path]`): `.npy` bytes, and the seeded
//! mutations the fuzz tests feed the readers.

#![allow(dead_code)] // each crate uses what it needs

/// An `.npy` (v1.0, little-endian, C order) of `descr` (`<f4`, `<i8`, …), `shape` and raw `data`.
pub fn npy_bytes(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_s = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_s}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((header.len() as u16).to_le_bytes());
    b.extend(header.as_bytes());
    b.extend(data);
    b
}

/// f32s as little-endian bytes.
pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// One of `seeds` mutated a few times (byte changes, bit flips, insertions, deletions,
/// truncations, "interesting" values, repeats), or (1 in 10) random bytes, or (1 in 10) two seeds
/// spliced.
pub fn mutate(rng: &mut attt2m::Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    if rng.below(10) == 0 {
        let n = rng.below(300);
        return (0..n).map(|_| rng.below(256) as u8).collect();
    }
    let mut v = seeds[rng.below(seeds.len())].clone();
    if rng.below(10) == 0 {
        let other = &seeds[rng.below(seeds.len())];
        let (a, b) = (rng.below(v.len() + 1), rng.below(other.len() + 1));
        v.truncate(a);
        v.extend_from_slice(&other[b..]);
    }
    for _ in 0..1 + rng.below(6) {
        if v.is_empty() {
            break;
        }
        let i = rng.below(v.len());
        match rng.below(7) {
            0 => v[i] = rng.below(256) as u8,
            1 => v[i] ^= 1 << rng.below(8),
            2 => v.insert(i, rng.below(256) as u8),
            3 => {
                v.remove(i);
            }
            4 => v.truncate(i),
            // A digit run, a huge number, a quote or bracket, NaN, a separator.
            5 => {
                let s: &[u8] = [&b"99999999999999999999"[..], b"-1", b"1e39", b"\"", b"]", b"{", b"NaN", b"#", b"\n"][rng.below(9)];
                v.splice(i..i, s.iter().copied());
            }
            _ => v.extend_from_within(i..v.len().min(i + 64)),
        }
    }
    v
}
