//! Two different messages for one slot of the run: one of them is not the sender's. An open router
//! cannot tell a forger from an agent, but it can see two different commands for one agent and
//! tick, or a frame of this run that the world did not publish. Either is counted (`cmd/conflict`,
//! `frame/conflict`), raises one event and fails the run's health; the first command of an agent
//! and tick to arrive is the one used.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};

use stmr_proto::AgentId;
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::Key;
use stmr_rundir::NO_AGENT;

use super::inbound::dropped;

/// What [`Commands::check`] made of a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Seen {
    /// The first command of this agent and tick.
    First,
    /// The same bytes again.
    Again,
    /// Different from the first: one of the two is not the agent's.
    Conflict,
}

/// The commands of the last `window` ticks, as they arrived (their encoded bytes).
#[derive(Debug)]
pub(super) struct Commands {
    window: u64,
    seen: BTreeMap<(u64, AgentId), Box<[u8]>>,
}

impl Commands {
    pub(super) fn new(window: u64) -> Self {
        Self { window: window.max(1), seen: BTreeMap::new() }
    }

    /// Judge agent `agent`'s command `bytes` of tick `tick`, and remember the first one.
    pub(super) fn check(&mut self, agent: AgentId, tick: u64, bytes: &[u8]) -> Seen {
        match self.seen.get(&(tick, agent)) {
            None => {
                self.seen.insert((tick, agent), bytes.into());
                Seen::First
            }
            Some(first) if **first == *bytes => Seen::Again,
            Some(_) => Seen::Conflict,
        }
    }

    /// Whether tick `tick` is still remembered at tick `k`.
    pub(super) fn covers(&self, tick: u64, k: u64) -> bool {
        tick.saturating_add(self.window) >= k
    }

    /// Forget the ticks that tick `k` no longer covers.
    pub(super) fn advance(&mut self, k: u64) {
        let keep = self.seen.split_off(&(k.saturating_sub(self.window), 0));
        self.seen = keep;
    }
}

/// The frames the world published lately (the whole frames and the near ones of each tick, as
/// keyed hashes of their encoded bytes), for telling its own frames from others on its keys.
#[derive(Debug, Clone, Default)]
pub struct Published(Arc<Mutex<Recent>>);

#[derive(Debug, Default)]
struct Recent {
    /// Per tick, oldest first: the hashes of every frame published for it.
    ticks: VecDeque<(u64, Vec<u64>)>,
    /// Keyed per run (SipHash with random keys): nobody can make a frame that hashes as ours.
    hasher: std::hash::RandomState,
}

/// How many ticks of published frames are remembered: a frame comes back to the world's own
/// subscriber within the same tick.
const PUBLISHED_KEPT: usize = 8;

impl Published {
    /// Remember frame `bytes` of tick `tick`, published now.
    pub fn add(&self, tick: u64, bytes: &[u8]) {
        let mut r = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let h = std::hash::BuildHasher::hash_one(&r.hasher, bytes);
        match r.ticks.back_mut() {
            Some((t, hashes)) if *t == tick => hashes.push(h),
            _ => {
                if r.ticks.len() >= PUBLISHED_KEPT {
                    r.ticks.pop_front();
                }
                r.ticks.push_back((tick, vec![h]));
            }
        }
    }

    /// Whether `bytes` are one of the frames remembered.
    #[must_use]
    pub fn contains(&self, bytes: &[u8]) -> bool {
        let r = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let h = std::hash::BuildHasher::hash_one(&r.hasher, bytes);
        r.ticks.iter().any(|(_, hashes)| hashes.contains(&h))
    }

    /// Whether a frame of tick `tick` that is not the world's could pass for one: from the oldest
    /// remembered tick to `ahead` ticks past the newest (what agents take). Older or further
    /// ones are stale or implausible to every agent, and harmless.
    #[must_use]
    pub fn within_reach(&self, tick: u64, ahead: u64) -> bool {
        let r = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let (first, last) = (r.ticks.front().map_or(0, |f| f.0), r.ticks.back().map_or(0, |f| f.0));
        tick >= first && tick <= last.saturating_add(ahead)
    }
}

/// The conflicts of one run so far, each kind reported by one event.
#[derive(Debug, Default)]
pub(super) struct Conflicts {
    /// The tick of each agent's first conflicting command.
    agents: BTreeMap<AgentId, u64>,
    /// The tick of the first forged frame.
    forged_frame: Option<u64>,
}

impl Conflicts {
    /// Two different commands for agent `agent` and tick `tick`: counted, and the event to
    /// raise (agent, kind, detail) the first time for this agent.
    pub(super) fn command(
        &mut self,
        drops: &SharedDrops,
        agent: AgentId,
        tick: u64,
    ) -> Option<(AgentId, &'static str, String)> {
        let detail = format!("two different commands for tick {tick} on key {}: possible forgery", Key::Cmd(agent));
        dropped(drops, "cmd", "conflict", &detail);
        if self.agents.contains_key(&agent) {
            return None;
        }
        self.agents.insert(agent, tick);
        Some((agent, "conflict", format!("{detail}; the first one to arrive was used")))
    }

    /// A frame of this run, of tick `tick`, that the world did not publish: counted, and the event
    /// to raise the first time.
    pub(super) fn frame(&mut self, drops: &SharedDrops, tick: u64) -> Option<(AgentId, &'static str, String)> {
        let detail =
            format!("a frame for tick {tick} on key {} that the world did not publish: possible forgery", Key::Frame);
        dropped(drops, "frame", "conflict", &detail);
        if self.forged_frame.is_some() {
            return None;
        }
        self.forged_frame = Some(tick);
        Some((NO_AGENT, "forged-frame", detail))
    }

    /// What the run's conflicts make of its health, one line each: the commands (the earliest
    /// conflict named), the frames the world did not publish, and conflicting frames heard by
    /// agents or the monitor when the world heard none (a forger on another router).
    #[must_use]
    pub(super) fn problems(&self, drops: &BTreeMap<String, BTreeMap<String, u64>>) -> Vec<String> {
        let count = |process: &str, key: &str| drops.get(process).and_then(|c| c.get(key)).copied().unwrap_or(0);
        let mut out = Vec::new();
        if let Some((agent, tick)) = self.agents.iter().min_by_key(|(a, t)| (**t, **a)) {
            let mut line = format!("conflicting commands for agent {agent} at tick {tick}: possible forgery");
            let total = count("world", "cmd/conflict");
            if total > 1 {
                let n = self.agents.len();
                line.push_str(&format!(
                    " ({total} conflicting commands in all, for {n} agent{})",
                    if n == 1 { "" } else { "s" }
                ));
            }
            out.push(line);
        }
        if let Some(tick) = self.forged_frame {
            let n = count("world", "frame/conflict");
            out.push(format!(
                "{n} frame(s) of this run that the world did not publish, the first for tick {tick}: possible forgery"
            ));
        } else {
            let heard: Vec<&String> = drops
                .iter()
                .filter(|(p, c)| *p != "world" && c.get("frame/conflict").is_some_and(|n| *n > 0))
                .map(|(p, _)| p)
                .collect();
            if let Some(first) = heard.first() {
                out.push(format!(
                    "{} process(es) ({first}{}) heard two different frames for one tick: possible forgery",
                    heard.len(),
                    if heard.len() > 1 { ", …" } else { "" }
                ));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_command_of_a_slot_is_kept_and_a_different_one_is_a_conflict() {
        let mut c = Commands::new(3);
        assert_eq!(c.check(2, 10, b"a"), Seen::First);
        assert_eq!(c.check(2, 10, b"a"), Seen::Again);
        assert_eq!(c.check(2, 10, b"b"), Seen::Conflict);
        assert_eq!(c.check(3, 10, b"b"), Seen::First, "another agent's slot");
        assert_eq!(c.check(2, 11, b"b"), Seen::First, "another tick's slot");
        c.advance(13);
        assert!(c.covers(10, 13) && !c.covers(9, 13));
        assert_eq!(c.check(2, 10, b"c"), Seen::Conflict, "tick 10 is still covered at 13");
        c.advance(14);
        assert_eq!(c.check(2, 10, b"c"), Seen::First, "forgotten");
    }

    #[test]
    fn the_world_knows_its_own_frames_and_which_others_could_pass_for_them() {
        let p = Published::default();
        assert!(p.within_reach(0, 40) && p.within_reach(40, 40) && !p.within_reach(41, 40));
        for i in 0..20u8 {
            p.add(u64::from(i), &[i; 4]);
        }
        assert!(p.contains(&[19; 4]) && p.contains(&[12; 4]));
        assert!(!p.contains(&[11; 4]) && !p.contains(&[19; 3]));
        assert!(p.within_reach(12, 40) && p.within_reach(20, 40) && p.within_reach(59, 40));
        assert!(!p.within_reach(11, 40) && !p.within_reach(60, 40) && !p.within_reach(u64::MAX, 40));
        // A tick's near frames and its whole frame: all of them known, kept as one tick.
        for near in [[20u8, 1], [20, 2], [20, 3]] {
            p.add(20, &near);
        }
        assert!(p.contains(&[20, 1]) && p.contains(&[20, 3]) && p.contains(&[13; 4]) && !p.contains(&[12; 4]));
    }

    #[test]
    fn conflicts_fail_the_run_with_a_reason_naming_them() {
        let drops = SharedDrops::default();
        let mut c = Conflicts::default();
        assert!(c.problems(&BTreeMap::new()).is_empty());
        assert!(c.command(&drops, 2, 869).is_some());
        assert!(c.command(&drops, 2, 870).is_none(), "one event per agent");
        assert!(c.command(&drops, 1, 900).is_some());
        assert!(c.command(&drops, 0, 869).is_some());
        assert_eq!(c.frame(&drops, 758).map(|e| (e.0, e.1)), Some((NO_AGENT, "forged-frame")));
        assert!(c.frame(&drops, 759).is_none());
        let by = BTreeMap::from([("world".to_owned(), drops.snapshot().by_reason())]);
        assert_eq!(by["world"]["cmd/conflict"], 4);
        assert_eq!(
            c.problems(&by),
            [
                "conflicting commands for agent 0 at tick 869: possible forgery (4 conflicting commands in all, for 3 agents)",
                "2 frame(s) of this run that the world did not publish, the first for tick 758: possible forgery",
            ]
        );
        let heard = BTreeMap::from([("agent/3".to_owned(), BTreeMap::from([("frame/conflict".to_owned(), 2)]))]);
        assert_eq!(
            Conflicts::default().problems(&heard),
            ["1 process(es) (agent/3) heard two different frames for one tick: possible forgery"]
        );
    }
}
