//! Plausible ticks: a receiver takes a stream's ticks only as they move forward by plausible
//! steps, so that one forged message with a far-away tick can do no more than its own tick's
//! worth of harm. A sender that really jumped (a world that restarted at tick 0, or one heard
//! again after a long partition) is followed again once it has sent `confirm` consecutive ticks.

/// What [`TickGate::check`] made of a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Ahead of the last tick by at most the window: take it.
    Next,
    /// Not after the last tick (a duplicate or an old message): drop it.
    Stale,
    /// Further ahead than the window: drop it.
    Implausible,
    /// The sender is followed again from this tick, after `confirm` consecutive ticks that were
    /// not plausible; `backwards` when it went back (a restarted sender). Take it.
    Resynced { backwards: bool },
}

impl Verdict {
    /// Whether the message is to be used.
    #[must_use]
    pub fn taken(self) -> bool {
        matches!(self, Self::Next | Self::Resynced { .. })
    }

    /// Drop reason, for the counters.
    #[must_use]
    pub fn reason(self) -> &'static str {
        match self {
            Self::Next | Self::Resynced { .. } => "taken",
            Self::Stale => "stale",
            Self::Implausible => "implausible-tick",
        }
    }
}

/// The plausibility state of one stream of ticks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TickGate {
    last: Option<u64>,
    window: u64,
    confirm: u32,
    /// The run of consecutive implausible ticks seen lately: (last of them, how many).
    candidate: Option<(u64, u32)>,
}

impl TickGate {
    /// A gate that takes ticks at most `window` (≥ 1) ahead of the last one, and follows a
    /// sender elsewhere after `confirm` (≥ 1) consecutive ticks.
    #[must_use]
    pub fn new(window: u64, confirm: u32) -> Self {
        Self { last: None, window: window.max(1), confirm: confirm.max(1), candidate: None }
    }

    /// The last tick taken.
    #[must_use]
    pub fn last(&self) -> Option<u64> {
        self.last
    }

    /// Judge `tick` (and remember it when it is taken).
    pub fn check(&mut self, tick: u64) -> Verdict {
        let Some(last) = self.last else {
            self.last = Some(tick);
            return Verdict::Next;
        };
        if tick > last && tick - last <= self.window {
            self.last = Some(tick);
            self.candidate = None;
            return Verdict::Next;
        }
        let n = match self.candidate {
            Some((c, n)) if c.checked_add(1) == Some(tick) => n + 1,
            _ => 1,
        };
        if n >= self.confirm {
            self.last = Some(tick);
            self.candidate = None;
            return Verdict::Resynced { backwards: tick <= last };
        }
        self.candidate = Some((tick, n));
        if tick <= last { Verdict::Stale } else { Verdict::Implausible }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_steps_within_the_window_are_taken() {
        let mut g = TickGate::new(10, 3);
        assert_eq!(g.check(5), Verdict::Next);
        assert_eq!(g.check(6), Verdict::Next);
        assert_eq!(g.check(16), Verdict::Next);
        assert_eq!(g.check(16), Verdict::Stale);
        assert_eq!(g.check(12), Verdict::Stale);
        assert_eq!(g.last(), Some(16));
    }

    #[test]
    fn one_forged_tick_far_ahead_changes_nothing() {
        let mut g = TickGate::new(10, 3);
        for t in 0..50 {
            assert!(g.check(t).taken());
            if t == 20 {
                // Five copies of one forged tick: never consecutive, never taken.
                for _ in 0..5 {
                    assert_eq!(g.check(1_000_000_000_000), Verdict::Implausible);
                }
            }
        }
        assert_eq!(g.last(), Some(49));
    }

    #[test]
    fn a_restarted_sender_is_followed_after_confirm_consecutive_ticks() {
        let mut g = TickGate::new(10, 3);
        for t in 0..100 {
            g.check(t);
        }
        assert_eq!(g.check(0), Verdict::Stale);
        assert_eq!(g.check(1), Verdict::Stale);
        assert_eq!(g.check(2), Verdict::Resynced { backwards: true });
        assert_eq!(g.check(3), Verdict::Next);
        // …and one heard again after a long gap, forwards.
        assert_eq!(g.check(500), Verdict::Implausible);
        assert_eq!(g.check(501), Verdict::Implausible);
        assert_eq!(g.check(502), Verdict::Resynced { backwards: false });
    }

    #[test]
    fn a_forged_first_tick_costs_at_most_confirm_real_ticks() {
        let mut g = TickGate::new(10, 3);
        assert!(g.check(u64::MAX).taken());
        assert_eq!(g.check(0), Verdict::Stale);
        assert_eq!(g.check(1), Verdict::Stale);
        assert!(g.check(2).taken());
        assert_eq!(g.check(u64::MAX), Verdict::Implausible, "u64::MAX + 1 must not wrap");
        assert!(g.check(3).taken());
    }
}
