//! The average-dwell-time gate (paper Eqs. 15–16) as a token bucket.
//!
//! Tokens live in [0, N₀] and start at N₀. Each step first refills
//! `tokens = min(N₀, tokens + elapsed / N_a)`, then decides: a switch of the tracked target needs
//! at least one token and spends it. Because the bucket never holds more than N₀ after a refill and
//! gains exactly (t − s)/N_a over [s, t], the switching signal satisfies
//! N_σ(t, s) ≤ N₀ + (t − s)/N_a on every window. The first acquisition of a target is not a switch.

use stmr_proto::AgentId;

/// What the gate decided this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GateDecision {
    /// The neighbour tracked from now on.
    pub target: Option<AgentId>,
    /// True when the tracked target changed from one neighbour to another.
    pub switched: bool,
}

/// Average-dwell-time gate of one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct DwellGate {
    enabled: bool,
    n0: f64,
    na: f64,
    tokens: f64,
    tracked: Option<AgentId>,
}

impl DwellGate {
    /// A gate with chatter bound `n0` ≥ 1 and average dwell time `na` > 0 (s); `enabled = false`
    /// switches instantly, as in the paper's runs without dwell time.
    #[must_use]
    pub fn new(enabled: bool, n0: f64, na: f64) -> Self {
        Self { enabled, n0, na, tokens: n0, tracked: None }
    }

    /// One step of `elapsed` seconds with the STMD's `candidate`; `tracked_present` tells whether
    /// the currently tracked neighbour still exists (a vanished target is dropped, and picking a
    /// new one is an acquisition, not a switch).
    pub fn step(&mut self, elapsed: f64, candidate: Option<AgentId>, tracked_present: bool) -> GateDecision {
        self.tokens = (self.tokens + elapsed / self.na).min(self.n0);
        if !tracked_present {
            self.tracked = None;
        }
        let switched = match (self.tracked, candidate) {
            (None, c) => {
                self.tracked = c;
                false
            }
            (Some(t), Some(c)) if c != t => {
                if !self.enabled {
                    self.tracked = Some(c);
                    true
                } else if self.tokens >= 1.0 {
                    self.tokens -= 1.0;
                    self.tracked = Some(c);
                    true
                } else {
                    false
                }
            }
            _ => false,
        };
        GateDecision { target: self.tracked, switched }
    }

    /// Tokens left.
    #[must_use]
    pub fn tokens(&self) -> f64 {
        self.tokens
    }

    /// The tracked neighbour.
    #[must_use]
    pub fn tracked(&self) -> Option<AgentId> {
        self.tracked
    }

    /// N_a (s).
    #[must_use]
    pub fn average_dwell_time(&self) -> f64 {
        self.na
    }
}

/// The window of a switching signal that comes closest to the average-dwell-time bound, or
/// exceeds it most.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DwellExcess {
    /// First and last tick of the window (both switches).
    pub from: u64,
    pub to: u64,
    /// N_σ over the window: the switches in [from, to].
    pub switches: usize,
    /// N_σ − (N₀ + (t − s)/N_a): the bound holds on every window exactly when this is ≤ 0.
    pub excess: f64,
}

/// Tolerance for [`DwellExcess::excess`] when checking the bound: it absorbs only the rounding of
/// the check itself (times are exact tick multiples k·dt), far below the one-switch granularity
/// of N_σ.
pub const DWELL_CHECK_TOLERANCE: f64 = 1e-9;

/// The worst window of a switching signal (`switch_ticks`: the ticks at which it changed from
/// one target to another, ascending) against N_σ(t, s) ≤ N₀ + (t − s)/N_a, over every window
/// whose ends are switch times (the binding windows: any other window contains no more switches
/// and is at least as long). `None` for a signal without switches. Pure; the gate's own test,
/// `stmr paper`'s claim and the recorded-run test all judge the bound with it.
#[must_use]
pub fn worst_dwell_excess(switch_ticks: &[u64], dt: f64, n0: f64, na: f64) -> Option<DwellExcess> {
    let mut worst: Option<DwellExcess> = None;
    for (i, &from) in switch_ticks.iter().enumerate() {
        for (j, &to) in switch_ticks.iter().enumerate().skip(i) {
            let switches = j - i + 1;
            let span = to.saturating_sub(from) as f64 * dt;
            let excess = switches as f64 - (n0 + span / na);
            if worst.is_none_or(|w| excess > w.excess) {
                worst = Some(DwellExcess { from, to, switches, excess });
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The gate's switches must respect the bound on every window.
    fn assert_dwell_bound(switch_ticks: &[u64], dt: f64, n0: f64, na: f64) {
        if let Some(w) = worst_dwell_excess(switch_ticks, dt, n0, na) {
            assert!(
                w.excess <= DWELL_CHECK_TOLERANCE,
                "{} switches in [{}, {}] s exceed N0 + (t-s)/Na by {}",
                w.switches,
                w.from as f64 * dt,
                w.to as f64 * dt,
                w.excess
            );
        }
    }

    #[test]
    fn dwell_excess_is_positive_exactly_when_a_window_breaks_the_bound() {
        let excess = |ticks: &[u64]| worst_dwell_excess(ticks, 0.1, 1.0, 1.0).map(|w| w.excess);
        // N₀ = 1, N_a = 1 s, dt = 0.1 s: two switches need ≥ 1 s between them.
        assert!(excess(&[0, 10]).unwrap() <= 1e-12);
        assert!(excess(&[0, 9]).unwrap() > 0.0);
        // Three switches 1 s apart are fine; the window of all three: 3 ≤ 1 + 2.
        assert!(excess(&[0, 10, 20]).unwrap() <= 1e-12);
        assert_eq!(excess(&[]), None);
        // One switch: 1 − N₀ = 0.
        assert_eq!(excess(&[5]), Some(0.0));
        // The worst window is reported: [12, 15] holds 3 switches in 0.3 s, 3 − 1.3 = 1.7 over.
        let w = worst_dwell_excess(&[0, 12, 14, 15, 40], 0.1, 1.0, 1.0).unwrap();
        assert_eq!((w.from, w.to, w.switches), (12, 15, 3));
        assert!((w.excess - 1.7).abs() < 1e-12);
    }

    #[test]
    fn random_candidate_sequences_never_violate_the_dwell_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        for case in 0..40 {
            let dt = [0.05, 0.01, 0.1, 0.033][case % 4];
            let n0 = [1.0, 1.0, 2.0, 3.5][case % 4];
            let na = [10f64.ln() / 0.7, 1.5, 0.2, 0.07][(case / 4) % 4];
            let mut gate = DwellGate::new(true, n0, na);
            let mut switches = Vec::new();
            let mut candidate = None;
            for tick in 0..20_000u64 {
                // Candidates change often (and sometimes every tick) to stress the gate.
                if rng.random_bool(0.3) {
                    candidate = if rng.random_bool(0.05) { None } else { Some(rng.random_range(0..6u32)) };
                }
                let d = gate.step(dt, candidate, true);
                assert!(gate.tokens() >= 0.0 && gate.tokens() <= n0);
                if d.switched {
                    switches.push(tick);
                }
            }
            assert!(switches.len() > 10, "case {case}: the test must exercise switching");
            assert_dwell_bound(&switches, dt, n0, na);
        }
    }

    #[test]
    fn the_bound_is_tight_for_a_chattering_candidate() {
        // dt/N_a = 1/16 exactly: a candidate that always differs from the tracked target switches
        // at tick 1 (initial token), then every 16 ticks, exactly as N0 + (t − s)/N_a allows.
        let (dt, na) = (0.0625, 1.0);
        let mut gate = DwellGate::new(true, 1.0, na);
        gate.step(dt, Some(0), true);
        let mut switch_ticks = Vec::new();
        for tick in 1..=400u64 {
            let other = if gate.tracked() == Some(0) { 1 } else { 0 };
            if gate.step(dt, Some(other), true).switched {
                switch_ticks.push(tick);
            }
        }
        let expected: Vec<u64> = (0..25).map(|m| 1 + 16 * m).collect();
        assert_eq!(switch_ticks, expected);
    }

    #[test]
    fn without_dwell_every_change_of_candidate_is_a_switch() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut gate = DwellGate::new(false, 1.0, 3.29);
        let mut previous: Option<u32> = None;
        for _ in 0..5_000 {
            let c = Some(rng.random_range(0..4u32));
            let d = gate.step(0.05, c, true);
            let expected = previous.is_some() && previous != c;
            assert_eq!(d.switched, expected);
            assert_eq!(d.target, c);
            previous = c;
        }
    }

    #[test]
    fn acquisition_is_not_a_switch_and_closed_gate_keeps_target() {
        let mut gate = DwellGate::new(true, 1.0, 2.0);
        assert_eq!(gate.step(0.1, Some(4), true), GateDecision { target: Some(4), switched: false });
        assert_eq!(gate.step(0.1, Some(5), true), GateDecision { target: Some(5), switched: true });
        assert_eq!(gate.step(0.1, Some(6), true), GateDecision { target: Some(5), switched: false });
        // Candidate gone: keep tracking.
        assert_eq!(gate.step(0.1, None, true), GateDecision { target: Some(5), switched: false });
        // Tracked target vanished: re-acquire without spending a token.
        let before = gate.tokens();
        let d = gate.step(0.1, Some(6), false);
        assert_eq!(d, GateDecision { target: Some(6), switched: false });
        assert!((gate.tokens() - (before + 0.05)).abs() < 1e-12);
    }
}
