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

/// RMS distance of the points from their centroid (m): the radius `stmr sweep`'s cohesion uses.
#[must_use]
pub fn rms_radius(points: &[(f64, f64)]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let (cx, cy) = centroid(points);
    (points.iter().map(|&(x, y)| (x - cx).powi(2) + (y - cy).powi(2)).sum::<f64>() / points.len() as f64).sqrt()
}

/// Least-squares slope of `y` against `x` (0 for fewer than two distinct x).
#[must_use]
pub fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    if n < 2 {
        return 0.0;
    }
    let (mx, my) = (x[..n].iter().sum::<f64>() / n as f64, y[..n].iter().sum::<f64>() / n as f64);
    let sxx: f64 = x[..n].iter().map(|a| (a - mx).powi(2)).sum();
    let sxy: f64 = x[..n].iter().zip(&y[..n]).map(|(a, b)| (a - mx) * (b - my)).sum();
    if sxx > 0.0 { sxy / sxx } else { 0.0 }
}

/// Component label of every point in the graph joining points closer than `link` (labels are
/// the smallest index of each component).
#[must_use]
pub fn group_labels(points: &[(f64, f64)], link: f64) -> Vec<usize> {
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parent: Vec<usize> = (0..points.len()).collect();
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            if (points[i].0 - points[j].0).hypot(points[i].1 - points[j].1) <= link {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    (0..points.len()).map(|i| root(&mut parent, i)).collect()
}

/// Splits and rejoins of factions between consecutive samples of group labels: a split is a
/// group of at least `2 × faction` agents whose agents, one sample later, make up at least two
/// groups of at least `faction` each (counted once per extra piece); a rejoin is the same
/// backwards in time (at least two such groups become one).
#[must_use]
pub fn faction_events(samples: &[Vec<usize>], faction: usize) -> (usize, usize) {
    // Pieces of at least `faction` agents that the groups of `a` leave in `b`.
    let pieces = |a: &[usize], b: &[usize]| -> usize {
        let mut out = 0;
        let mut seen: Vec<usize> = a.to_vec();
        seen.sort_unstable();
        seen.dedup();
        for g in seen {
            let members: Vec<usize> = (0..a.len()).filter(|&i| a[i] == g).collect();
            if members.len() < 2 * faction {
                continue;
            }
            let mut by: std::collections::BTreeMap<usize, usize> = std::collections::BTreeMap::new();
            for &i in &members {
                *by.entry(b[i]).or_default() += 1;
            }
            let big = by.values().filter(|&&c| c >= faction).count();
            out += big.saturating_sub(1);
        }
        out
    };
    samples.windows(2).fold((0, 0), |(s, m), w| (s + pieces(&w[0], &w[1]), m + pieces(&w[1], &w[0])))
}

/// The bi-agent error state (γ_a, γ_b) of the paper's stability analysis (Eqs. 12–13): agent a
/// at `a` pursues b at `b`; γ_a = φ − θ_a is b's bearing from a's heading and γ_b = θ_b − φ is
/// b's heading off the line of sight φ from a to b (both wrapped).
#[must_use]
pub fn bi_agent_error(a: (f64, f64, f64), b: (f64, f64, f64)) -> (f64, f64) {
    let phi = (b.1 - a.1).atan2(b.0 - a.0);
    (stmr_proto::wrap_angle(phi - a.2), stmr_proto::wrap_angle(b.2 - phi))
}

/// The solution at time `t` of the paper's linearised bi-agent error dynamics (Eq. 14),
/// ė = [[α − K, α], [−α, −α]] e, from `e0`: e^{At} e₀ in closed form.
#[must_use]
pub fn linearised_bi_agent(alpha: f64, k: f64, e0: (f64, f64), t: f64) -> (f64, f64) {
    let (a11, a12, a21, a22) = (alpha - k, alpha, -alpha, -alpha);
    // e^{At} = e^{st} (c(t) I + g(t) (A − sI)), s = tr/2, with c, g from Δ = s² − det.
    let s = (a11 + a22) / 2.0;
    let delta = s * s - (a11 * a22 - a12 * a21);
    let (c, g) = if delta > 1e-15 {
        let w = delta.sqrt();
        ((w * t).cosh(), (w * t).sinh() / w)
    } else if delta < -1e-15 {
        let w = (-delta).sqrt();
        ((w * t).cos(), (w * t).sin() / w)
    } else {
        (1.0, t)
    };
    let e = (s * t).exp();
    let (x, y) = e0;
    (e * (c * x + g * ((a11 - s) * x + a12 * y)), e * (c * y + g * (a21 * x + (a22 - s) * y)))
}

/// The eigenvalue of Eq. 14 with the largest real part (its real part).
#[must_use]
pub fn bi_agent_rate(alpha: f64, k: f64) -> f64 {
    let s = -k / 2.0;
    let delta = s * s - alpha * k;
    if delta > 0.0 { s + delta.sqrt() } else { s }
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

pub use stmr_proto::unwrap_angles as unwrap;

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
    /// Each trial's distance from the mean path, averaged over agents and ticks (m): one value
    /// per trial, for tests between sets of trials.
    pub per_trial: Vec<f64>,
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
    let mut per_trial = vec![0.0; trials.len()];
    for i in 0..agents {
        for k in 0..ticks {
            let (mx, my) = trials.iter().fold((0.0, 0.0), |(a, b), tr| (a + tr[k][i].0 / r, b + tr[k][i].1 / r));
            let var = trials.iter().map(|tr| (tr[k][i].0 - mx).powi(2) + (tr[k][i].1 - my).powi(2)).sum::<f64>() / r;
            mean[i][k] = (mx, my);
            rms[i][k] = var.sqrt();
            total += var.sqrt();
            for (d, tr) in per_trial.iter_mut().zip(trials) {
                *d += (tr[k][i].0 - mx).hypot(tr[k][i].1 - my);
            }
        }
    }
    let cells = (agents * ticks).max(1) as f64;
    per_trial.iter_mut().for_each(|d| *d /= cells);
    Spread { mean, rms, overall: total / cells, per_trial }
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
        // Every corner is √½ from the centre.
        assert!((rms_radius(&sq) - 0.5f64.sqrt()).abs() < 1e-15);
        assert!((rms_radius(&[(0.0, 0.0), (2.0, 0.0), (0.0, 0.0), (2.0, 0.0)]) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn slope_of_a_line_and_of_noise_around_it() {
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| 3.0 - 0.5 * v).collect();
        assert!((slope(&x, &y) + 0.5).abs() < 1e-12);
        // Symmetric residuals (+1, −1, …) about the line leave its slope.
        let wobble: Vec<f64> = y.iter().enumerate().map(|(k, v)| v + if k % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let s = slope(&x, &wobble);
        assert!(s < -0.4 && s > -0.7, "{s}");
        assert_eq!(slope(&[1.0, 1.0], &[0.0, 5.0]), 0.0);
    }

    #[test]
    fn linearised_bi_agent_solution_matches_a_numerical_integration() {
        // RK4 on ė = A e with small steps, against the closed form, on both sides of K = 0 and
        // for real (K = 1) and complex (K = 0.1) eigenvalues.
        for k in [1.0, 0.1, 0.05, -0.05, -0.1] {
            let alpha = 0.1;
            let f = |e: (f64, f64)| ((alpha - k) * e.0 + alpha * e.1, -alpha * e.0 - alpha * e.1);
            let mut e = (0.02, -0.01);
            let h = 1e-3;
            for step in 1..=30_000 {
                let k1 = f(e);
                let k2 = f((e.0 + h / 2.0 * k1.0, e.1 + h / 2.0 * k1.1));
                let k3 = f((e.0 + h / 2.0 * k2.0, e.1 + h / 2.0 * k2.1));
                let k4 = f((e.0 + h * k3.0, e.1 + h * k3.1));
                e.0 += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                e.1 += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
                if step % 5000 == 0 {
                    let c = linearised_bi_agent(alpha, k, (0.02, -0.01), f64::from(step) * h);
                    assert!((c.0 - e.0).abs() < 1e-10 && (c.1 - e.1).abs() < 1e-10, "K = {k}: {c:?} vs {e:?}");
                }
            }
        }
        // Stable exactly for K > 0 (trace −K, determinant αK).
        assert!(bi_agent_rate(0.1, 0.1) < 0.0 && bi_agent_rate(0.1, 1.0) < 0.0);
        assert!(bi_agent_rate(0.1, -0.1) > 0.0);
        assert!((bi_agent_rate(0.1, 0.1) + 0.05).abs() < 1e-15);
        // Geometry: a heading +x at the origin, b at (1, 1) heading +y: γ_a = π/4, γ_b = π/4.
        let (ga, gb) = bi_agent_error((0.0, 0.0, 0.0), (1.0, 1.0, std::f64::consts::FRAC_PI_2));
        assert!((ga - std::f64::consts::FRAC_PI_4).abs() < 1e-15 && (gb - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    }

    #[test]
    fn factions_split_and_rejoin() {
        // Four agents together, then two pairs 5 m apart, then together again.
        let together = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.5, 0.0)];
        let apart = [(0.0, 0.0), (0.5, 0.0), (5.0, 0.0), (5.5, 0.0)];
        let labels = |p: &[(f64, f64)]| group_labels(p, 1.0);
        assert_eq!(labels(&together), vec![0, 0, 0, 0]);
        assert_eq!(labels(&apart), vec![0, 0, 2, 2]);
        let run = [labels(&together), labels(&apart), labels(&apart), labels(&together)];
        assert_eq!(faction_events(&run, 2), (1, 1));
        // One agent leaving is not a faction.
        let stray = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (9.0, 0.0)];
        assert_eq!(faction_events(&[labels(&together), labels(&stray), labels(&together)], 2), (0, 0));
        // Two pairs that were never one group merging is a rejoin without a split.
        assert_eq!(faction_events(&[labels(&apart), labels(&together)], 2), (0, 1));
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
        assert!(spread.per_trial.iter().all(|d| (d - 0.2).abs() < 1e-12), "{:?}", spread.per_trial);
        // Three trials at 0, 0 and 0.3: the mean is 0.1 away from the first two, 0.2 from the third.
        let uneven = trial_spread(&[shift(0.0), shift(0.0), shift(0.3)]);
        let want = [0.1, 0.1, 0.2];
        assert!(uneven.per_trial.iter().zip(want).all(|(d, w)| (d - w).abs() < 1e-12), "{:?}", uneven.per_trial);
    }

    #[test]
    fn simple_statistics() {
        assert_eq!(std_dev(&[1.0]), 0.0);
        assert!((std_dev(&[1.0, 3.0]) - 1.0).abs() < 1e-15);
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
    }
}
