//! Index gather from up to three sources; see `shaders/gather.wgsl` for the map encoding.

/// Map entry meaning "write zero".
pub const GATHER_ZERO: u32 = u32::MAX;

/// Map entry for element `idx` of source `src` (0, 1 or 2).
pub fn gather_index(src: u32, idx: usize) -> u32 {
    assert!(src < 3 && idx < (1 << 30));
    (src << 30) | idx as u32
}

/// Whether `map` (of `n` entries) names only elements of sources of `lens` elements (or
/// [`GATHER_ZERO`]); else what is wrong, naming the first bad entry.
pub fn check_map(map: &[u32], lens: &[usize], n: usize) -> Result<(), String> {
    if lens.is_empty() || lens.len() > 3 || map.len() != n {
        return Err(format!("{} sources (1 to 3) and a map of {} for {n} elements", lens.len(), map.len()));
    }
    for (i, &m) in map.iter().enumerate().filter(|(_, &m)| m != GATHER_ZERO) {
        let (s, idx) = ((m >> 30) as usize, (m & 0x3fff_ffff) as usize);
        match lens.get(s) {
            None => return Err(format!("map entry {i} names source {s}, but there are {}", lens.len())),
            Some(&l) if idx >= l => return Err(format!("map entry {i} names element {idx} of source {s}, which has {l}")),
            _ => {}
        }
    }
    Ok(())
}

/// The elements each source needs (one past the largest index the map names in it).
pub fn map_reach(map: &[u32], sources: usize) -> [u64; 3] {
    let mut reach = [0u64; 3];
    for &m in map.iter().filter(|&&m| m != GATHER_ZERO) {
        let (s, i) = ((m >> 30) as usize, (m & 0x3fff_ffff) as u64);
        if s < sources {
            reach[s] = reach[s].max(i + 1);
        }
    }
    reach
}

/// `out[i] = sources[map[i] >> 30][map[i] & 0x3fffffff]`.
pub fn gather(sources: &[&[f32]], map: &[u32]) -> Vec<f32> {
    map.iter()
        .map(|&m| if m == GATHER_ZERO { 0.0 } else { sources[(m >> 30) as usize][(m & 0x3fff_ffff) as usize] })
        .collect()
}
