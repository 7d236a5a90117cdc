//! Swarm metrics over headings (radians) and per-agent switching statistics.

use stmr_proto::wrap_angle;

/// Mean of the unit heading vectors (cos, sin); (0, 0) for empty input.
fn mean_vector(h: &[f64]) -> (f64, f64) {
    if h.is_empty() {
        return (0.0, 0.0);
    }
    let (c, s) = h.iter().fold((0.0, 0.0), |(c, s), &t| (c + t.cos(), s + t.sin()));
    let n = h.len() as f64;
    (c / n, s / n)
}

/// Polarisation P = |mean of the unit heading vectors| ∈ [0, 1]; 0 for empty input.
#[must_use]
pub fn polarisation(h: &[f64]) -> f64 {
    let (c, s) = mean_vector(h);
    c.hypot(s)
}

/// Circular mean heading atan2(mean sin, mean cos), in (−π, π]; 0 for empty input.
#[must_use]
pub fn mean_heading(h: &[f64]) -> f64 {
    let (c, s) = mean_vector(h);
    wrap_angle(s.atan2(c))
}

/// Heading variance: mean of wrap(θ_i − θ̄)² with θ̄ the circular mean; 0 for empty input.
#[must_use]
pub fn heading_variance(h: &[f64]) -> f64 {
    if h.is_empty() {
        return 0.0;
    }
    let m = mean_heading(h);
    h.iter().map(|&t| wrap_angle(t - m).powi(2)).sum::<f64>() / h.len() as f64
}

/// Circular variance 1 − P (1 for empty input).
#[must_use]
pub fn circular_variance(h: &[f64]) -> f64 {
    1.0 - polarisation(h)
}

/// Average dwell time elapsed / switches; `None` when there were no switches.
#[must_use]
pub fn average_dwell_time(elapsed: f64, switches: u64) -> Option<f64> {
    (switches > 0).then(|| elapsed / switches as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn equal_headings() {
        for &h in &[0.0, 1.0, -2.5, PI, -PI, PI - 1e-9, -PI + 1e-9, 3.0 * PI - 0.1] {
            let hs = vec![h; 7];
            assert!((polarisation(&hs) - 1.0).abs() < 1e-12, "{h}");
            let m = mean_heading(&hs);
            assert!(m > -PI && m <= PI);
            assert!(wrap_angle(m - h).abs() < 1e-12, "{h} -> {m}");
            assert!(heading_variance(&hs) < 1e-20);
            assert!(circular_variance(&hs).abs() < 1e-12);
        }
    }

    #[test]
    fn evenly_spread() {
        for n in 2..=50 {
            for off in [0.0, 0.3, -2.0] {
                let hs: Vec<f64> = (0..n).map(|k| wrap_angle(off + 2.0 * PI * k as f64 / n as f64)).collect();
                assert!(polarisation(&hs) < 1e-12, "n {n}");
                assert!((circular_variance(&hs) - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn variance_of_symmetric_pairs() {
        for &m in &[0.0, 1.2, PI, -PI + 0.05, PI - 0.05] {
            for &a in &[0.0, 0.1, 0.5, 1.0, 1.5] {
                let hs = [wrap_angle(m + a), wrap_angle(m - a), wrap_angle(m + a), wrap_angle(m - a)];
                assert!((heading_variance(&hs) - a * a).abs() < 1e-12, "m {m} a {a}");
                let p = a.cos(); // |mean of (cos, sin)| of ±a around m
                assert!((polarisation(&hs) - p).abs() < 1e-12);
                assert!((circular_variance(&hs) - (1.0 - p)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn empty_and_dwell() {
        assert_eq!(polarisation(&[]), 0.0);
        assert_eq!(mean_heading(&[]), 0.0);
        assert_eq!(heading_variance(&[]), 0.0);
        assert_eq!(average_dwell_time(3.0, 0), None);
        assert_eq!(average_dwell_time(3.0, 4), Some(0.75));
    }
}
