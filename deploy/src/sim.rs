//! The in-process simulator: the world and N agents stepped in one process with exactly the
//! library code the separate processes run (SPEC §5 step order).

use stmr_agent::{Agent, AgentError};
use stmr_config::Scenario;
use stmr_proto::{AgentId, AttentionReport, PoseFrame, VelocityCommand};
use stmr_world::World;

/// One tick of a run: the tick-k poses and the decisions taken from them.
#[derive(Debug)]
pub struct TickView<'a> {
    pub frame: &'a PoseFrame,
    pub t: f64,
    /// Commands and attention reports of the decisions, in id order 0..N−1.
    pub commands: &'a [VelocityCommand],
    pub reports: &'a [AttentionReport],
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
    commands: Vec<VelocityCommand>,
    reports: Vec<AttentionReport>,
}

impl Simulation {
    /// Tick 0 of `scenario` (initial conditions from `scenario.seed`).
    #[must_use]
    pub fn new(scenario: &Scenario) -> Self {
        let n = scenario.agents as usize;
        Self {
            ticks: scenario.ticks(),
            world: World::new(scenario, scenario.seed),
            agents: (0..scenario.agents).map(|id| Agent::new(id, scenario)).collect(),
            commands: Vec::with_capacity(n),
            reports: Vec::with_capacity(n),
        }
    }

    /// Number of steps; ticks 0..=ticks are observed.
    #[must_use]
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Run every tick, calling `observe` once per tick (0..=ticks) before the world moves on.
    pub fn run<E>(&mut self, mut observe: impl FnMut(&TickView<'_>) -> Result<(), E>) -> Result<(), E>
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
            observe(&TickView { frame, t, commands: &self.commands, reports: &self.reports })?;
            if tick >= self.ticks {
                return Ok(());
            }
            let commands = &self.commands;
            self.world.step(|id| commands.get(id as usize).copied());
        }
    }
}
