//! The measurements behind the claims table, as pure functions of recorded positions, headings
//! and switching signals (no I/O), each tested against hand-computed cases.

use stmr_proto::AgentId;

/// Centroid of a set of points (origin for none).
#[must_use]
pub fn centroid(points: &[(f64, f64)]) -> (f64, f64) {
    if points.is_empty() {
        return (0.0, 0.0);
    }
    let n = points.len() as f64;
    let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
    (sx / n, sy / n)
}

/// Largest distance of a point from the centroid (m): the swarm's radius.
#[must_use]
pub fn swarm_radius(points: &[(f64, f64)]) -> f64 {
    let (cx, cy) = centroid(points);
    points.iter().map(|&(x, y)| (x - cx).hypot(y - cy)).fold(0.0, f64::max)
}

/// Every pairwise distance (m), i < j.
fn pairwise(points: &[(f64, f64)]) -> impl Iterator<Item = f64> + '_ {
    points.iter().enumerate().flat_map(move |(i, a)| points[i + 1..].iter().map(move |b| (a.0 - b.0).hypot(a.1 - b.1)))
}

/// Mean distance over all pairs (m); 0 for fewer than two points.
#[must_use]
pub fn mean_pairwise_distance(points: &[(f64, f64)]) -> f64 {
    let (sum, count) = pairwise(points).fold((0.0, 0usize), |(s, c), d| (s + d, c + 1));
    if count == 0 { 0.0 } else { sum / count as f64 }
}

/// Smallest distance over all pairs (m); infinite for fewer than two points.
#[must_use]
pub fn min_pairwise_distance(points: &[(f64, f64)]) -> f64 {
    pairwise(points).fold(f64::INFINITY, f64::min)
}

/// The ticks at which a switching signal changes from one target to another (the first
/// acquisition, and losing a target, are not switches).
#[must_use]
pub fn switch_ticks(targets: &[Option<AgentId>]) -> Vec<usize> {
    targets
        .windows(2)
        .enumerate()
        .filter_map(|(k, w)| match (w[0], w[1]) {
            (Some(a), Some(b)) if a != b => Some(k + 1),
            _ => None,
        })
        .collect()
}

/// The average dwell time (t − t₀)/N_σ(t₀, t) at every tick (t₀ = 0), NaN before the first
/// switch.
#[must_use]
pub fn average_dwell_series(t: &[f64], switches: &[usize]) -> Vec<f64> {
    let mut next = 0;
    t.iter()
        .enumerate()
        .map(|(k, &tk)| {
            while next < switches.len() && switches[next] <= k {
                next += 1;
            }
            if next == 0 { f64::NAN } else { (tk - t[0]) / next as f64 }
        })
        .collect()
}

/// Unwrapped angles: consecutive differences taken in (−π, π].
#[must_use]
pub fn unwrap(angles: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(angles.len());
    let mut acc = match angles.first() {
        Some(&a) => a,
        None => return out,
    };
    out.push(acc);
    for w in angles.windows(2) {
        acc += stmr_proto::wrap_angle(w[1] - w[0]);
        out.push(acc);
    }
    out
}

/// The first time from which |value| stays within `tol` to the end; `None` if it never does
/// (or ends outside).
#[must_use]
pub fn settling_time(t: &[f64], values: &[f64], tol: f64) -> Option<f64> {
    let last_outside = values.iter().rposition(|v| v.is_nan() || v.abs() > tol);
    match last_outside {
        None => t.first().copied(),
        Some(k) if k + 1 < values.len().min(t.len()) => Some(t[k + 1]),
        Some(_) => None,
    }
}

/// How repeated trials of one run spread around their mean.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Spread {
    /// Mean path of every agent, `[i][k]`.
    pub mean: Vec<Vec<(f64, f64)>>,
    /// RMS deviation of the trials from the mean path, `[i][k]` (m).
    pub rms: Vec<Vec<f64>>,
    /// That deviation averaged over agents and ticks (m): how much the trials vary.
    pub overall: f64,
}

/// Repeated trials of the same run: `trials[r][k][i]` is agent i's position at tick k of trial r
/// (trials of different lengths are cut to the shortest).
#[must_use]
pub fn trial_spread(trials: &[Vec<Vec<(f64, f64)>>]) -> Spread {
    let Some(first) = trials.first() else {
        return Spread::default();
    };
    let ticks = trials.iter().map(Vec::len).min().unwrap_or(0);
    let agents = first.first().map_or(0, Vec::len);
    let r = trials.len() as f64;
    let mut mean = vec![vec![(0.0, 0.0); ticks]; agents];
    let mut rms = vec![vec![0.0; ticks]; agents];
    let mut total = 0.0;
    for i in 0..agents {
        for k in 0..ticks {
            let (mx, my) = trials.iter().fold((0.0, 0.0), |(a, b), tr| (a + tr[k][i].0 / r, b + tr[k][i].1 / r));
            let var = trials.iter().map(|tr| (tr[k][i].0 - mx).powi(2) + (tr[k][i].1 - my).powi(2)).sum::<f64>() / r;
            mean[i][k] = (mx, my);
            rms[i][k] = var.sqrt();
            total += var.sqrt();
        }
    }
    let cells = (agents * ticks).max(1) as f64;
    Spread { mean, rms, overall: total / cells }
}

/// Population standard deviation (0 for fewer than two values).
#[must_use]
pub fn std_dev(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let n = values.len() as f64;
    let m = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt()
}

/// Arithmetic mean (NaN for none).
#[must_use]
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_of_a_unit_square() {
        let sq = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)];
        assert_eq!(centroid(&sq), (0.5, 0.5));
        assert!((swarm_radius(&sq) - 0.5f64.sqrt()).abs() < 1e-15);
        // 4 sides of 1 and 2 diagonals of √2.
        assert!((mean_pairwise_distance(&sq) - (4.0 + 2.0 * 2f64.sqrt()) / 6.0).abs() < 1e-15);
        assert_eq!(min_pairwise_distance(&sq), 1.0);
        assert_eq!(min_pairwise_distance(&sq[..1]), f64::INFINITY);
        assert_eq!(mean_pairwise_distance(&[]), 0.0);
    }

    #[test]
    fn switches_are_changes_between_targets_only() {
        let s = [None, Some(1), Some(1), Some(2), None, Some(3), Some(1), Some(1)];
        assert_eq!(switch_ticks(&s), vec![3, 6]);
    }

    #[test]
    fn average_dwell_is_elapsed_time_over_switches() {
        let t: Vec<f64> = (0..6).map(f64::from).collect();
        let a = average_dwell_series(&t, &[2, 4]);
        assert!(a[0].is_nan() && a[1].is_nan());
        assert_eq!(&a[2..], &[2.0, 3.0, 2.0, 2.5]);
    }

    #[test]
    fn unwrap_follows_a_spinning_heading() {
        let spin: Vec<f64> = (0..50).map(|k| stmr_proto::wrap_angle(0.3 * f64::from(k))).collect();
        let u = unwrap(&spin);
        for (k, v) in u.iter().enumerate() {
            assert!((v - 0.3 * k as f64).abs() < 1e-12);
        }
    }

    #[test]
    fn settling_is_the_start_of_the_final_stretch_within_tolerance() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        assert_eq!(settling_time(&t, &[0.5, 0.01, 0.2, 0.01, 0.0], 0.05), Some(3.0));
        assert_eq!(settling_time(&t, &[0.0; 5], 0.05), Some(0.0));
        assert_eq!(settling_time(&t, &[0.0, 0.0, 0.0, 0.0, 1.0], 0.05), None);
        assert_eq!(settling_time(&t, &[0.0, 0.0, f64::NAN, 0.0, 0.0], 0.05), Some(3.0));
    }

    #[test]
    fn spread_of_identical_and_offset_trials() {
        let base: Vec<Vec<(f64, f64)>> = (0..4).map(|k| vec![(f64::from(k), 0.0), (0.0, f64::from(k))]).collect();
        let same = trial_spread(&[base.clone(), base.clone()]);
        assert_eq!(same.overall, 0.0);
        assert_eq!(same.mean[1][3], (0.0, 3.0));
        assert!(same.rms.iter().flatten().all(|&r| r == 0.0));
        // Two trials ±d apart: each deviates d from the mean.
        let shift = |d: f64| base.iter().map(|row| row.iter().map(|&(x, y)| (x + d, y)).collect()).collect();
        let spread = trial_spread(&[shift(0.2), shift(-0.2)]);
        assert!((spread.overall - 0.2).abs() < 1e-12);
        assert!(spread.mean[0].iter().zip(&base).all(|(m, b)| (m.0 - b[0].0).abs() < 1e-12));
    }

    #[test]
    fn simple_statistics() {
        assert_eq!(std_dev(&[1.0]), 0.0);
        assert!((std_dev(&[1.0, 3.0]) - 1.0).abs() < 1e-15);
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
    }
}
