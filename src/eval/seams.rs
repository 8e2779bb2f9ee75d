//! Seams of long motions: joint speed and acceleration in the frames around each segment
//! boundary (a text switch) and each window slide, against the same statistics inside segments.
//! A seam that jumps shows as boundary speeds or accelerations above the inside distribution
//! (more than 5% of boundary samples above the inside 95th percentile, or a mean ratio well
//! above 1). `attt2m seams` runs it over composed motions.

use crate::{Error, Result, Tensor};

/// Samples each side of a boundary frame F: the speeds and accelerations at F-2..F+2.
pub const AROUND: usize = 2;

/// Samples inside a segment stay this many frames away from any seam and from the clip's ends.
pub const CLEARANCE: usize = 8;

/// Mean joint speed (m/s) between consecutive frames, `T - 1` values: entry t is frames t→t+1.
pub fn joint_speed(joints: &Tensor, fps: f32) -> Result<Vec<f64>> {
    let (t, j) = dims(joints)?;
    let p = &joints.data;
    Ok((0..t.saturating_sub(1))
        .map(|f| {
            let s: f64 = (0..j).map(|k| dist(&p[(f + 1) * j * 3 + k * 3..], &p[f * j * 3 + k * 3..], None)).sum();
            s / j as f64 * fps as f64
        })
        .collect())
}

/// Mean joint acceleration magnitude (m/s²), `T - 2` values: entry t is centred on frame t + 1.
pub fn joint_accel(joints: &Tensor, fps: f32) -> Result<Vec<f64>> {
    let (t, j) = dims(joints)?;
    let p = &joints.data;
    let at = |f: usize, k: usize| &p[f * j * 3 + k * 3..f * j * 3 + k * 3 + 3];
    Ok((1..t.saturating_sub(1))
        .map(|f| {
            let s: f64 = (0..j).map(|k| dist(at(f + 1, k), at(f, k), Some(at(f - 1, k)))).sum();
            s / j as f64 * (fps as f64).powi(2)
        })
        .collect())
}

fn dims(joints: &Tensor) -> Result<(usize, usize)> {
    match joints.shape.as_slice() {
        &[t, j, 3] => Ok((t, j)),
        s => Err(Error::invalid(format!("joints: expected shape (T, J, 3), got {s:?}"))),
    }
}

/// |a - b| or, with `c`, |a - 2b + c|.
fn dist(a: &[f32], b: &[f32], c: Option<&[f32]>) -> f64 {
    (0..3)
        .map(|i| {
            let d = a[i] as f64 - b[i] as f64 - c.map_or(0.0, |c| b[i] as f64 - c[i] as f64);
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// Summary of a set of samples.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Samples.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

impl Stats {
    /// Of `v`.
    pub fn of(v: &[f64]) -> Stats {
        if v.is_empty() {
            return Stats::default();
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let p95 = s[((s.len() as f64 * 0.95).ceil() as usize).clamp(1, s.len()) - 1];
        Stats { n: s.len(), mean: s.iter().sum::<f64>() / s.len() as f64, p95, max: s[s.len() - 1] }
    }
}

/// Speed and acceleration at one kind of place.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Kinematics {
    /// Seams of this kind measured (0 for the inside).
    pub seams: usize,
    /// Joint speed, m/s.
    pub speed: Stats,
    /// Joint acceleration, m/s².
    pub accel: Stats,
    /// Share of the speed samples above the inside's 95th percentile (0.05 when no different);
    /// `None` when either side has no samples (segments too short to have an inside).
    pub speed_above_inside_p95: Option<f64>,
    /// Share of the acceleration samples above the inside's 95th percentile, or `None`.
    pub accel_above_inside_p95: Option<f64>,
}

/// The seams of a set of motions.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SeamReport {
    /// Inside segments, away from every seam.
    pub inside: Kinematics,
    /// Around text switches (where a segment starts after another, or after the prefix).
    pub switches: Kinematics,
    /// Around window slides within a segment.
    pub slides: Kinematics,
}

/// One motion to measure: its joints `[T, J, 3]`, frame rate, and the first frames of its
/// segments after a switch and after each slide.
pub struct SeamInput<'a> {
    /// Joint positions.
    pub joints: &'a Tensor,
    /// Frames per second.
    pub fps: f32,
    /// Frames where a new text starts.
    pub switches: &'a [usize],
    /// Frames where the window slid.
    pub slides: &'a [usize],
}

/// Measures `motions` ([`AROUND`] samples each side of a seam, inside samples [`CLEARANCE`]
/// frames from any seam).
pub fn measure(motions: &[SeamInput<'_>]) -> Result<SeamReport> {
    let (mut inside, mut sw, mut sl) = ((Vec::new(), Vec::new()), (Vec::new(), Vec::new()), (Vec::new(), Vec::new()));
    let (mut n_sw, mut n_sl) = (0, 0);
    for m in motions {
        let v = joint_speed(m.joints, m.fps)?;
        let a = joint_accel(m.joints, m.fps)?;
        let frames = m.joints.shape[0];
        let all: Vec<usize> = m.switches.iter().chain(m.slides).copied().collect();
        // Speed sample t spans frames t, t+1; acceleration sample t is centred on frame t + 1.
        let near = |f: usize| f < CLEARANCE || f + CLEARANCE >= frames || all.iter().any(|&s| f.abs_diff(s) < CLEARANCE);
        for (t, &x) in v.iter().enumerate() {
            if !near(t) && !near(t + 1) {
                inside.0.push(x);
            }
        }
        for (t, &x) in a.iter().enumerate() {
            if !near(t + 1) {
                inside.1.push(x);
            }
        }
        for (seams, acc, count) in [(m.switches, &mut sw, &mut n_sw), (m.slides, &mut sl, &mut n_sl)] {
            for &f in seams.iter().filter(|&&f| f > AROUND && f + AROUND + 1 < frames) {
                *count += 1;
                acc.0.extend_from_slice(&v[f - AROUND..f + AROUND]);
                acc.1.extend_from_slice(&a[f - AROUND - 1..f + AROUND - 1]);
            }
        }
    }
    let (speed, accel) = (Stats::of(&inside.0), Stats::of(&inside.1));
    // A share of nothing, or above the percentile of nothing, is no figure.
    let share = |x: &[f64], inside: &Stats| (!x.is_empty() && inside.n > 0).then(|| x.iter().filter(|&&v| v > inside.p95).count() as f64 / x.len() as f64);
    let inside_k = Kinematics { seams: 0, speed_above_inside_p95: (speed.n > 0).then_some(0.05), accel_above_inside_p95: (accel.n > 0).then_some(0.05), speed, accel };
    let of = |s: &(Vec<f64>, Vec<f64>), seams: usize| Kinematics {
        seams,
        speed: Stats::of(&s.0),
        accel: Stats::of(&s.1),
        speed_above_inside_p95: share(&s.0, &inside_k.speed),
        accel_above_inside_p95: share(&s.1, &inside_k.accel),
    };
    Ok(SeamReport { switches: of(&sw, n_sw), slides: of(&sl, n_sl), inside: inside_k })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Joints moving at constant velocity, with a jump of `jump` metres at frame `at`.
    fn walk(frames: usize, at: usize, jump: f32) -> Tensor {
        let mut d = Vec::new();
        for f in 0..frames {
            for j in 0..3 {
                let x = 0.05 * f as f32 + if f >= at { jump } else { 0.0 };
                d.extend_from_slice(&[x, j as f32, 0.1 * (f as f32 * 0.3).sin()]);
            }
        }
        Tensor::new(vec![frames, 3, 3], d).unwrap()
    }

    #[test]
    fn a_jump_at_a_switch_shows_and_a_smooth_switch_does_not() {
        let smooth = walk(100, 50, 0.0);
        let r = measure(&[SeamInput { joints: &smooth, fps: 20.0, switches: &[50], slides: &[] }]).unwrap();
        assert_eq!((r.switches.seams, r.switches.speed.n, r.switches.accel.n), (1, 4, 4));
        assert!((r.switches.speed.mean / r.inside.speed.mean - 1.0).abs() < 0.2, "{r:?}");
        assert!(r.switches.accel_above_inside_p95.unwrap() <= 0.5, "{r:?}");
        let jumpy = walk(100, 50, 0.3);
        let r = measure(&[SeamInput { joints: &jumpy, fps: 20.0, switches: &[50], slides: &[] }]).unwrap();
        assert!(r.switches.speed.max > 5.0 * r.inside.speed.max, "{r:?}");
        assert!(r.switches.accel_above_inside_p95.unwrap() >= 0.5, "{r:?}");
        // Constant velocity: 0.05 m per frame at 20 fps is 1 m/s along x, plus the wobble.
        assert!((r.inside.speed.mean - 1.0).abs() < 0.7, "{r:?}");
    }

    #[test]
    fn no_inside_gives_no_share() {
        // 20 frames with a switch at 10: every frame is within CLEARANCE of an end or the seam.
        let short = walk(20, 10, 0.3);
        let r = measure(&[SeamInput { joints: &short, fps: 20.0, switches: &[10], slides: &[] }]).unwrap();
        assert_eq!((r.inside.speed.n, r.switches.seams), (0, 1), "{r:?}");
        assert_eq!((r.inside.speed_above_inside_p95, r.switches.speed_above_inside_p95, r.switches.accel_above_inside_p95), (None, None, None));
        assert_eq!(r.slides.speed_above_inside_p95, None);
    }
}
