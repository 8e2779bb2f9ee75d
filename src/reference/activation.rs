//! Activations as PyTorch defines them.

use crate::ops::Act;

/// erf to double precision: a Taylor series near 0, a continued fraction for erfc in the tails.
pub fn erf(x: f64) -> f64 {
    let z = x.abs();
    let r = if z < 2.5 {
        let (mut term, mut sum, z2) = (z, z, z * z);
        for n in 1..200 {
            term *= -z2 / n as f64;
            let t = term / (2 * n + 1) as f64;
            sum += t;
            if t.abs() < 1e-17 * sum.abs() {
                break;
            }
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else {
        // erfc(z) = exp(-z^2)/sqrt(pi) / (z + (1/2)/(z + 1/(z + (3/2)/(z + 2/(z + ...)))))
        let mut f = z;
        for n in (1..80).rev() {
            f = z + (n as f64 / 2.0) / f;
        }
        1.0 - (-z * z).exp() / std::f64::consts::PI.sqrt() / f
    };
    if x < 0.0 { -r } else { r }
}

/// One activation.
pub fn activate(v: f32, act: Act) -> f32 {
    match act {
        Act::None => v,
        Act::Relu => v.max(0.0),
        Act::Gelu => (0.5 * v as f64 * (1.0 + erf(v as f64 / std::f64::consts::SQRT_2))) as f32,
        Act::QuickGelu => v / (1.0 + (-1.702 * v).exp()),
        Act::LeakyRelu => if v >= 0.0 { v } else { crate::ops::LEAKY_SLOPE * v },
    }
}

/// Elementwise activation of a slice.
pub fn activation(x: &[f32], act: Act) -> Vec<f32> {
    x.iter().map(|&v| activate(v, act)).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn erf_known_values() {
        for (x, want) in [(0.0, 0.0), (0.5, 0.5204998778130465), (1.0, 0.8427007929497149), (2.0, 0.9953222650189527), (3.0, 0.9999779095030014), (-1.5, -0.9661051464753108)] {
            assert!((super::erf(x) - want).abs() < 1e-14, "erf({x})");
        }
    }
}
