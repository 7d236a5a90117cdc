//! Message types of SPEC §3. All angles in radians, lengths in metres, times in seconds.

use serde::{Deserialize, Serialize};

/// Agent identifier, 0..N−1 in simulation, configured per robot in a fleet.
pub type AgentId = u32;

/// Identity of one run of a world: drawn at random when the world starts, carried by its frames
/// and clock, and by every command decided on them. A receiver keeps to the run it follows, so a
/// stray world, a replay or a restarted world's old agents cannot mix into it. 0 is no run (the
/// in-process simulator, a stop before any frame).
pub type RunId = u64;

/// Raw pose of one agent in the common arena frame, as the world (or a relay) publishes it.
///
/// `v` and `omega` are the velocity the agent moves with at this tick: the last command the
/// world applied (the scenario's initial speed and ω = 0 at tick 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub agent: AgentId,
    pub tick: u64,
    pub stamp: f64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
}

/// All raw poses of one tick, sorted by agent id with no duplicates: one message per tick per
/// subscriber instead of N.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseFrame {
    pub tick: u64,
    pub stamp: f64,
    pub poses: Vec<Pose>,
}

impl PoseFrame {
    /// The pose of `agent`, if present (binary search: frames are sorted by id).
    #[must_use]
    pub fn get(&self, agent: AgentId) -> Option<&Pose> {
        self.poses.binary_search_by_key(&agent, |p| p.agent).ok().map(|i| &self.poses[i])
    }
}

/// What the world publishes on `frame` each tick: the frame, in its run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameMsg {
    pub run: RunId,
    pub frame: PoseFrame,
}

/// What an agent publishes on `cmd/<id>` each tick, one message for everything it decided: the
/// command for the world and what it attended to for the world's recorder and the monitor
/// (`None` on a parting stop). `run` is the run of the frame it decided on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmdMsg {
    pub run: RunId,
    pub command: VelocityCommand,
    pub attention: Option<AttentionReport>,
}

impl CmdMsg {
    /// A parting stop for `agent` at `tick`, in `run`.
    #[must_use]
    pub fn stop(run: RunId, agent: AgentId, tick: u64) -> Self {
        Self { run, command: VelocityCommand::stop(agent, tick), attention: None }
    }
}

/// An agent's velocity command for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VelocityCommand {
    pub agent: AgentId,
    pub tick: u64,
    pub v: f64,
    pub omega: f64,
}

impl VelocityCommand {
    /// The stop command.
    #[must_use]
    pub fn stop(agent: AgentId, tick: u64) -> Self {
        Self { agent, tick, v: 0.0, omega: 0.0 }
    }
}

/// One directed attention edge: the reporting agent attended to `neighbour`.
///
/// It carries two weights, both ≥ 0, and the monitor builds its graphs from one of them
/// ([`EdgeWeight`], chosen per run):
/// - `weight`, the coupling coefficient of the law (1 for Vicsek, MA-WFI and STMR, ψ(r) for
///   Cucker–Smale): constant while the agents stay within reach of each other;
/// - `feedback`, the magnitude of the term the law took from that neighbour at that tick (rad/s
///   of turn rate, or m/s² for Cucker–Smale): it fades as the agents agree.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AttentionEdge {
    pub neighbour: AgentId,
    pub weight: f64,
    pub feedback: f64,
}

impl AttentionEdge {
    /// The edge's weight under `w`.
    #[must_use]
    pub fn weight_under(&self, w: EdgeWeight) -> f64 {
        match w {
            EdgeWeight::Coupling => self.weight,
            EdgeWeight::Feedback => self.feedback,
        }
    }
}

/// Which weight of the attention edges the monitor's graphs use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EdgeWeight {
    /// The law's coupling coefficient ([`AttentionEdge::weight`]).
    #[default]
    Coupling,
    /// The magnitude of the feedback term taken from the neighbour ([`AttentionEdge::feedback`]).
    Feedback,
}

impl EdgeWeight {
    /// Both weightings, coupling first.
    pub const ALL: [Self; 2] = [Self::Coupling, Self::Feedback];

    /// The name scenarios and the command line use.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Coupling => "coupling",
            Self::Feedback => "feedback",
        }
    }
}

impl std::fmt::Display for EdgeWeight {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EdgeWeight {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|w| w.name() == s).ok_or_else(|| format!("`{s}`: expected coupling or feedback"))
    }
}

/// What an STMD-based controller saw and decided this tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StmdReport {
    /// y₁: the largest |flow| (rad/s) over pixels that see a neighbour; 0 when none does.
    pub peak_flow: f64,
    /// y₂: body azimuth (rad) of that peak; 0 when none.
    pub bearing: f64,
    /// The STMD's candidate (the neighbour seen at the peak).
    pub candidate: Option<AgentId>,
    /// The neighbour tracked after the dwell-time gate (what the controller steers to).
    pub target: Option<AgentId>,
    /// True when this tick's decision switched from one tracked target to another.
    pub switched: bool,
    /// Dwell-gate tokens left after this tick's decision.
    pub tokens: f64,
}

/// What one agent attended to at one tick: the monitor builds its graphs from these alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttentionReport {
    pub agent: AgentId,
    pub tick: u64,
    pub edges: Vec<AttentionEdge>,
    pub stmd: Option<StmdReport>,
}

impl AttentionReport {
    /// Whether the report can be one of a swarm of `agents`: each neighbour one of the swarm's
    /// ids, and at most one edge per other agent. The reason it cannot, as a drop label. (Keeps
    /// what a receiver holds per report bounded by the run's own N.)
    pub fn check(&self, agents: AgentId) -> Result<(), &'static str> {
        if self.edges.len() >= agents.max(1) as usize {
            return Err("too-many-edges");
        }
        if self.edges.iter().any(|e| e.neighbour >= agents) {
            return Err("unknown-neighbour");
        }
        Ok(())
    }
}

/// How the world advances time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    Lockstep,
    Realtime,
    Relay,
}

/// The world's clock: published before the first frame, every twentieth of the run and the
/// last, and otherwise before a frame at most every 100 ms of wall time, and once more with `finished = true` (same
/// tick) when the run is over. Progress and the run's mode come from it; no tick waits for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockTick {
    /// The run this clock belongs to.
    pub run: RunId,
    pub tick: u64,
    pub stamp: f64,
    pub dt: f64,
    pub mode: ClockMode,
    /// Number of steps of the run (ticks 0..=ticks), when known.
    pub ticks: Option<u64>,
    /// True on the last message of a run.
    pub finished: bool,
}

/// A process's drop counters (SPEC §3, §9): how many inbound samples it could not use, by
/// `key/reason` (e.g. `frame/decode`), sorted by name, names unique. Served by every process on
/// its `drops/<process>` queryable; the world records them in the run log and `summary.json`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DropCounts {
    pub counts: Vec<(String, u64)>,
}

impl DropCounts {
    /// Most counters a report may carry.
    pub const MAX_COUNTERS: usize = 256;
    /// Longest counter name (bytes).
    pub const MAX_NAME: usize = 64;

    /// The counters as a map.
    #[must_use]
    pub fn to_map(&self) -> std::collections::BTreeMap<String, u64> {
        self.counts.iter().cloned().collect()
    }
}

impl From<&crate::drops::Drops> for DropCounts {
    fn from(d: &crate::drops::Drops) -> Self {
        Self { counts: d.by_reason().into_iter().collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(agent: AgentId, neighbours: &[AgentId]) -> AttentionReport {
        let edges =
            neighbours.iter().map(|&neighbour| AttentionEdge { neighbour, weight: 1.0, feedback: 0.5 }).collect();
        AttentionReport { agent, tick: 0, edges, stmd: None }
    }

    #[test]
    fn an_attention_report_is_checked_against_the_swarm_it_claims_to_be_of() {
        // Every other agent of 5 is the most a report can name (Vicsek, Cucker–Smale).
        assert_eq!(report(0, &[1, 2, 3, 4]).check(5), Ok(()));
        assert_eq!(report(0, &[]).check(5), Ok(()));
        assert_eq!(report(3, &[1]).check(5), Ok(()));
        assert_eq!(report(0, &[5]).check(5), Err("unknown-neighbour"));
        // More edges than there are other agents: forged, whatever their ids.
        assert_eq!(report(0, &[1, 1, 2, 2, 3]).check(5), Err("too-many-edges"));
        assert_eq!(report(0, &[0]).check(1), Err("too-many-edges"));
    }
}
