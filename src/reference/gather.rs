//! Index gather from up to three sources; see `shaders/gather.wgsl` for the map encoding.

/// Map entry meaning "write zero".
pub const GATHER_ZERO: u32 = u32::MAX;

/// Map entry for element `idx` of source `src` (0, 1 or 2).
pub fn gather_index(src: u32, idx: usize) -> u32 {
    assert!(src < 3 && idx < (1 << 30));
    (src << 30) | idx as u32
}

/// `out[i] = sources[map[i] >> 30][map[i] & 0x3fffffff]`.
pub fn gather(sources: &[&[f32]], map: &[u32]) -> Vec<f32> {
    map.iter()
        .map(|&m| if m == GATHER_ZERO { 0.0 } else { sources[(m >> 30) as usize][(m & 0x3fff_ffff) as usize] })
        .collect()
}
