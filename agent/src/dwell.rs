//! The average-dwell-time gate (paper Eqs. 7–8) as a token bucket.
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Check N_σ(t, s) ≤ N₀ + (t − s)/N_a on every window [s, t] whose ends are switch times (the
    /// binding windows: any other window contains no more switches and is at least as long).
    /// Times are exact tick multiples k·dt; 1e-9 absorbs only the rounding of this very check,
    /// far below the one-switch granularity of N_σ.
    fn assert_dwell_bound(switch_ticks: &[u64], dt: f64, n0: f64, na: f64) {
        for i in 0..switch_ticks.len() {
            for j in i..switch_ticks.len() {
                let count = (j - i + 1) as f64;
                let span = (switch_ticks[j] - switch_ticks[i]) as f64 * dt;
                assert!(
                    count <= n0 + span / na + 1e-9,
                    "{count} switches in [{}, {}] s exceed N0 + (t-s)/Na = {}",
                    switch_ticks[i] as f64 * dt,
                    switch_ticks[j] as f64 * dt,
                    n0 + span / na
                );
            }
        }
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
