//! The in-process simulator: the world, N agents and the monitor's tracker stepped in one
//! process with exactly the library code the separate processes run (SPEC §5 step order).

use stmr_agent::{Agent, AgentError};
use stmr_monitor::{MetricsRow, Tracker};
use stmr_proto::{AgentId, AttentionReport, PoseFrame, Scenario, VelocityCommand};
use stmr_world::World;

/// One tick of a run: the tick-k poses, the decisions taken from them, and the metrics.
#[derive(Debug)]
pub struct TickView<'a> {
    pub frame: &'a PoseFrame,
    pub t: f64,
    /// Commands and attention reports of the decisions, in id order 0..N−1.
    pub commands: &'a [VelocityCommand],
    pub reports: &'a [AttentionReport],
    pub metrics: &'a MetricsRow,
}

impl TickView<'_> {
    /// The target agent `id` tracked in this tick's decision.
    #[must_use]
    pub fn target(&self, id: AgentId) -> Option<AgentId> {
        self.reports.get(id as usize).and_then(|r| r.stmd.and_then(|s| s.target))
    }
}

/// A whole swarm in one process.
#[derive(Debug)]
pub struct Simulation {
    ticks: u64,
    world: World,
    agents: Vec<Agent>,
    tracker: Tracker,
    commands: Vec<VelocityCommand>,
    reports: Vec<AttentionReport>,
}

impl Simulation {
    /// Tick 0 of `scenario` (initial conditions from `scenario.seed`).
    #[must_use]
    pub fn new(scenario: &Scenario) -> Self {
        let world = World::new(scenario, scenario.seed);
        let ids: Vec<AgentId> = (0..scenario.agents).collect();
        Self {
            ticks: scenario.ticks(),
            world,
            agents: ids.iter().map(|&id| Agent::new(id, scenario)).collect(),
            tracker: Tracker::new(&ids),
            commands: Vec::with_capacity(ids.len()),
            reports: Vec::with_capacity(ids.len()),
        }
    }

    /// Number of steps; ticks 0..=ticks are observed.
    #[must_use]
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    #[must_use]
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// Run every tick, calling `observe` once per tick (0..=ticks) before the world moves on.
    /// Returns the last tick's metrics.
    pub fn run<E>(&mut self, mut observe: impl FnMut(&TickView<'_>) -> Result<(), E>) -> Result<MetricsRow, E>
    where
        E: From<AgentError>,
    {
        loop {
            let frame = self.world.frame();
            let tick = frame.tick;
            self.commands.clear();
            self.reports.clear();
            for agent in &mut self.agents {
                let d = agent.decide(frame)?;
                self.commands.push(d.command);
                self.reports.push(d.attention);
            }
            let t = self.world.time_of(tick);
            let metrics = self.tracker.observe(tick, t, &frame.poses, &self.reports);
            observe(&TickView { frame, t, commands: &self.commands, reports: &self.reports, metrics: &metrics })?;
            if tick >= self.ticks {
                return Ok(metrics);
            }
            let commands = &self.commands;
            self.world.step(|id| commands.get(id as usize).copied());
        }
    }
}
