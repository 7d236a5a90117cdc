//! Plausible ticks: a receiver takes a stream's ticks only as they move forward by plausible
//! steps, so that one forged message with a far-away tick can do no more than its own tick's
//! worth of harm. A sender that really jumped (a world that restarted at tick 0, or one heard
//! again after a long partition) is followed again once it has sent `confirm` consecutive ticks.
//! Ticks belong to a run ([`crate::RunId`]): messages of another run are dropped, and a new run
//! is followed once it has sent `confirm` consecutive ticks with no tick of the followed run in
//! between (a restarted world), never while the followed run goes on (a stray world).

use crate::RunId;

/// How far ahead of the last frame taken a frame may be, in simulated seconds: what agents and
/// the monitor take (a world heard again after a short partition), and what the world watches
/// for forgeries of its own frames.
pub const FRAME_WINDOW_S: f64 = 2.0;

/// [`FRAME_WINDOW_S`] in ticks of `dt` (at least 1).
#[must_use]
pub fn frame_window(dt: f64) -> u64 {
    // A validated dt is finite and positive; the ratio is a small whole number of ticks.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (FRAME_WINDOW_S / dt).ceil().max(1.0) as u64;
    n
}

/// What [`TickGate::check`] made of a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Ahead of the last tick by at most the window: take it.
    Next,
    /// Not after the last tick (a duplicate or an old message): drop it.
    Stale,
    /// Further ahead than the window: drop it.
    Implausible,
    /// Of another run than the one followed: drop it.
    OtherRun,
    /// The sender is followed again from this tick, after `confirm` consecutive ticks that were
    /// not plausible; `backwards` when it went back, `new_run` when they are of another run (a
    /// restarted sender, either way: start afresh). Take it.
    Resynced { backwards: bool, new_run: bool },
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
            Self::OtherRun => "other-run",
        }
    }
}

/// The plausibility state of one stream of ticks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TickGate {
    /// The run followed and its last tick taken.
    last: Option<(RunId, u64)>,
    window: u64,
    confirm: u32,
    /// The consecutive ticks not taken seen lately: (their run, last of them, how many).
    candidate: Option<(RunId, u64, u32)>,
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
        self.last.map(|(_, t)| t)
    }

    /// The run followed (of the last tick taken).
    #[must_use]
    pub fn run(&self) -> Option<RunId> {
        self.last.map(|(r, _)| r)
    }

    /// Judge `tick` of a stream without runs (all of run 0).
    pub fn check(&mut self, tick: u64) -> Verdict {
        self.check_run(0, tick)
    }

    /// Judge `tick` of run `run` (and remember it when it is taken).
    pub fn check_run(&mut self, run: RunId, tick: u64) -> Verdict {
        let Some((followed, last)) = self.last else {
            self.last = Some((run, tick));
            return Verdict::Next;
        };
        if run == followed && tick > last && tick - last <= self.window {
            self.last = Some((run, tick));
            self.candidate = None;
            return Verdict::Next;
        }
        let n = match self.candidate {
            Some((r, c, n)) if r == run && c.checked_add(1) == Some(tick) => n + 1,
            _ => 1,
        };
        if n >= self.confirm {
            self.last = Some((run, tick));
            self.candidate = None;
            return Verdict::Resynced { backwards: tick <= last, new_run: run != followed };
        }
        self.candidate = Some((run, tick, n));
        if run != followed {
            Verdict::OtherRun
        } else if tick <= last {
            Verdict::Stale
        } else {
            Verdict::Implausible
        }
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
        assert_eq!(g.check(2), Verdict::Resynced { backwards: true, new_run: false });
        assert_eq!(g.check(3), Verdict::Next);
        // …and one heard again after a long gap, forwards.
        assert_eq!(g.check(500), Verdict::Implausible);
        assert_eq!(g.check(501), Verdict::Implausible);
        assert_eq!(g.check(502), Verdict::Resynced { backwards: false, new_run: false });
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

    #[test]
    fn another_run_is_dropped_while_the_followed_one_goes_on() {
        let mut g = TickGate::new(10, 3);
        for t in 0..20 {
            assert_eq!(g.check_run(7, t), Verdict::Next);
            // A stray world of run 8, at the same pace: never three in a row.
            assert_eq!(g.check_run(8, t), Verdict::OtherRun);
        }
        assert_eq!(g.run(), Some(7));
        assert_eq!(Verdict::OtherRun.reason(), "other-run");
        assert!(!Verdict::OtherRun.taken());
    }

    #[test]
    fn a_new_run_is_followed_after_confirm_consecutive_ticks_even_forwards() {
        let mut g = TickGate::new(10, 3);
        for t in 0..5 {
            g.check_run(7, t);
        }
        // A world restarted at a tick that would have been plausible for the old run.
        assert_eq!(g.check_run(9, 5), Verdict::OtherRun);
        assert_eq!(g.check_run(9, 6), Verdict::OtherRun);
        assert_eq!(g.check_run(9, 7), Verdict::Resynced { backwards: false, new_run: true });
        assert_eq!(g.check_run(9, 8), Verdict::Next);
        assert_eq!(g.check_run(7, 9), Verdict::OtherRun, "the old run is not followed any more");
        assert_eq!((g.run(), g.last()), (Some(9), Some(8)));
        // Consecutive means the same run too: 10, 11 of run 3 then 12 of run 4 is no streak.
        assert_eq!(g.check_run(3, 10), Verdict::OtherRun);
        assert_eq!(g.check_run(3, 11), Verdict::OtherRun);
        assert_eq!(g.check_run(4, 12), Verdict::OtherRun);
        assert_eq!(g.check_run(9, 9), Verdict::Next);
    }
}
