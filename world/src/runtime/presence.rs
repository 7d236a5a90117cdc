//! Presence of the simulated world's agents: who is alive, who is lost (stopped, not waited
//! for), and the join / rejoin / loss events.

use std::collections::BTreeSet;

use stmr_proto::AgentId;

use super::Events;

#[derive(Debug, Default)]
pub(super) struct Presence {
    /// Liveliness token present.
    pub alive: BTreeSet<AgentId>,
    /// Declared lost (gone, or missed a deadline): stopped, and not waited for.
    pub lost: BTreeSet<AgentId>,
    /// Ever seen (a first appearance is a join, a later one a rejoin).
    seen: BTreeSet<AgentId>,
}

impl Presence {
    pub fn alive_changed(&mut self, events: &mut Events, tick: u64, agent: AgentId, up: bool) {
        if up {
            if self.alive.insert(agent) {
                let kind = if self.seen.insert(agent) { "joined" } else { "rejoined" };
                self.lost.remove(&agent);
                events.push(tick, agent, kind, "liveliness token appeared");
            }
        } else if self.alive.remove(&agent) && self.lost.insert(agent) {
            events.push(tick, agent, "lost", "liveliness token gone; stopped");
        }
    }

    /// After the start wait: every agent not present is lost from tick 0.
    pub fn absent_at_start(&mut self, events: &mut Events, agents: u32) {
        for agent in 0..agents {
            if !self.alive.contains(&agent) {
                self.lost.insert(agent);
                events.push(0, agent, "lost", "absent at start; stopped");
            }
        }
    }

    /// Agents the lockstep world waits for.
    pub fn expected(&self) -> Vec<AgentId> {
        self.alive.difference(&self.lost).copied().collect()
    }

    /// Whether the lockstep world waits for `agent` ([`Self::expected`] holds it).
    pub fn is_expected(&self, agent: AgentId) -> bool {
        self.alive.contains(&agent) && !self.lost.contains(&agent)
    }
}
