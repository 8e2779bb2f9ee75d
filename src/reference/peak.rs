//! The scalar twin of `shaders/fma_peak.wgsl` (the roofline's FMA kernel): 8 chains per vec4 of
//! `x`, each `c = c * A + B` `iters` times, summed as the kernel sums them.

/// The chains' constants, as the kernel writes them.
pub const FMA_A: f32 = 1.0 - 1.0 / 2048.0;
pub const FMA_B: f32 = 1.0 / 4096.0;

/// `x` holds vec4s (length a multiple of 4); one vec4 out per vec4 in.
pub fn fma_chains(x: &[f32], iters: usize) -> Vec<f32> {
    x.iter()
        .map(|&v| {
            let mut c: [f32; 8] = std::array::from_fn(|j| v + 0.125 * j as f32);
            for _ in 0..iters {
                for cj in &mut c {
                    *cj = cj.mul_add(FMA_A, FMA_B);
                }
            }
            ((c[0] + c[1]) + (c[2] + c[3])) + ((c[4] + c[5]) + (c[6] + c[7]))
        })
        .collect()
}
