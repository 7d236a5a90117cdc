//! The in-process simulator: the world and N agents stepped in one process with exactly the
//! library code the separate processes run (SPEC §5 step order).

use rayon::prelude::*;
use stmr_agent::perception::Scene;
use stmr_agent::{Agent, AgentError, Decision};
use stmr_config::Scenario;
use stmr_proto::{AgentId, AttentionReport, Neighbourhoods, PoseFrame, VelocityCommand};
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

/// Below this many agents a tick is decided on the calling thread: handing out the work
/// costs more than it saves.
const PARALLEL_MIN_AGENTS: usize = 64;

/// A whole swarm in one process.
#[derive(Debug)]
pub struct Simulation {
    ticks: u64,
    world: World,
    agents: Vec<Agent>,
    commands: Vec<VelocityCommand>,
    reports: Vec<AttentionReport>,
    /// One grid over each tick's poses, shared by every agent's renderer.
    scene: Scene,
    /// With a vision range and perfect perception: each agent decides on its own neighbourhood,
    /// found once per tick for all (what `within` keeps of the whole frame, so the same
    /// decisions, without each agent scanning all N poses).
    range: Option<f64>,
    decisions: Vec<Option<Result<Decision, AgentError>>>,
    /// The threads the agents of one tick are decided on (none: the calling thread).
    pool: Option<rayon::ThreadPool>,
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
            scene: Scene::for_model(scenario.render.model),
            range: scenario.sensing.range.filter(|_| scenario.sensing.is_perfect()),
            decisions: Vec::with_capacity(n),
            pool: None,
        }
    }

    /// Decide each tick's agents on `threads` threads (0: one per core). Every agent decides
    /// from the same frame with its own state only, so the run is bit for bit the same
    /// whatever the number of threads.
    ///
    /// # Errors
    /// The threads could not be started.
    pub fn with_threads(mut self, threads: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let threads =
            if threads == 0 { std::thread::available_parallelism().map_or(1, std::num::NonZero::get) } else { threads };
        self.pool = if threads > 1 && self.agents.len() >= PARALLEL_MIN_AGENTS {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("stmr-sim-{i}"))
                    .build()?,
            )
        } else {
            None
        };
        Ok(self)
    }

    /// Threads a tick's agents are decided on.
    #[must_use]
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, rayon::ThreadPool::current_num_threads)
    }

    /// Number of steps; ticks 0..=ticks are observed.
    #[must_use]
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Run every tick, calling `observe` once per tick (0..=ticks), in tick order, with that
    /// tick's poses and decisions.
    ///
    /// On more than one thread, `observe` of tick k runs while the agents decide tick k + 1
    /// (the world has moved on by then; the view holds a copy of tick k's poses). The first
    /// error wins: `observe`'s of tick k before a decision's of tick k + 1.
    pub fn run<E>(&mut self, observe: impl FnMut(&TickView<'_>) -> Result<(), E> + Send) -> Result<(), E>
    where
        E: From<AgentError> + Send,
    {
        match self.pool.take() {
            Some(pool) => {
                let result = self.run_pipelined(&pool, observe);
                self.pool = Some(pool);
                result
            }
            None => self.run_serial(observe),
        }
    }

    fn run_serial<E>(&mut self, mut observe: impl FnMut(&TickView<'_>) -> Result<(), E>) -> Result<(), E>
    where
        E: From<AgentError>,
    {
        let Self { ticks, world, agents, commands, reports, scene, range, decisions, .. } = self;
        loop {
            let frame = world.frame();
            let tick = frame.tick;
            let near = sight(scene, *range, frame);
            decide_all(false, agents, decisions, frame, scene, near.as_ref(), commands, reports)?;
            observe(&TickView { frame, t: world.time_of(tick), commands, reports })?;
            if tick >= *ticks {
                return Ok(());
            }
            world.step(|id| commands.get(id as usize).copied());
        }
    }

    fn run_pipelined<E>(
        &mut self,
        pool: &rayon::ThreadPool,
        mut observe: impl FnMut(&TickView<'_>) -> Result<(), E> + Send,
    ) -> Result<(), E>
    where
        E: From<AgentError> + Send,
    {
        let Self { ticks, world, agents, commands, reports, scene, range, decisions, .. } = self;
        {
            let frame = world.frame();
            let near = sight(scene, *range, frame);
            pool.install(|| decide_all(true, agents, decisions, frame, scene, near.as_ref(), commands, reports))?;
        }
        // Tick k's poses and decisions while tick k + 1 is decided.
        let mut held = PoseFrame { tick: 0, stamp: 0.0, poses: Vec::new() };
        let (mut held_commands, mut held_reports) = (Vec::new(), Vec::new());
        loop {
            let tick = world.frame().tick;
            let t = world.time_of(tick);
            if tick >= *ticks {
                return observe(&TickView { frame: world.frame(), t, commands, reports });
            }
            held.clone_from(world.frame());
            std::mem::swap(commands, &mut held_commands);
            std::mem::swap(reports, &mut held_reports);
            world.step(|id| held_commands.get(id as usize).copied());
            let frame = world.frame();
            let near = sight(scene, *range, frame);
            let view = TickView { frame: &held, t, commands: &held_commands, reports: &held_reports };
            let (seen, decided) = pool.install(|| {
                rayon::join(
                    || observe(&view),
                    || decide_all(true, agents, decisions, frame, scene, near.as_ref(), commands, reports),
                )
            });
            seen?;
            decided?;
        }
    }
}

/// What the agents of `frame` see through: the neighbourhoods within `range`, or else the grid of
/// the whole frame (`scene`, rebuilt).
fn sight(scene: &mut Scene, range: Option<f64>, frame: &PoseFrame) -> Option<Neighbourhoods> {
    match range {
        Some(r) => Some(Neighbourhoods::new(frame, r)),
        None => {
            scene.rebuild(&frame.poses);
            None
        }
    }
}

/// `agent`'s decision on `frame`: on its neighbourhood when there is a range, which is all its
/// range would keep of the frame anyway.
fn decide_one(
    agent: &mut Agent,
    frame: &PoseFrame,
    scene: &Scene,
    near: Option<&Neighbourhoods>,
) -> Result<Decision, AgentError> {
    match near {
        Some(n) => agent.decide(&n.frame_of(frame, agent.id())),
        None => agent.decide_in(frame, Some(scene)),
    }
}

/// Every agent's decision on `frame`, in id order, into `commands` and `reports` (on the
/// current rayon pool when `parallel`).
#[allow(clippy::too_many_arguments)] // one tick's inputs and outputs, borrowed apart from one struct
fn decide_all(
    parallel: bool,
    agents: &mut [Agent],
    decisions: &mut Vec<Option<Result<Decision, AgentError>>>,
    frame: &PoseFrame,
    scene: &Scene,
    near: Option<&Neighbourhoods>,
    commands: &mut Vec<VelocityCommand>,
    reports: &mut Vec<AttentionReport>,
) -> Result<(), AgentError> {
    commands.clear();
    reports.clear();
    if parallel {
        decisions.clear();
        decisions.resize_with(agents.len(), || None);
        // Runs of 32 agents: enough to spread the load, few enough hand-overs.
        agents
            .par_iter_mut()
            .zip(decisions.par_iter_mut())
            .with_min_len(32)
            .for_each(|(agent, out)| *out = Some(decide_one(agent, frame, scene, near)));
        for d in decisions.drain(..).flatten() {
            let d = d?;
            commands.push(d.command);
            reports.push(d.attention);
        }
    } else {
        for agent in agents {
            let d = decide_one(agent, frame, scene, near)?;
            commands.push(d.command);
            reports.push(d.attention);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

    use super::*;

    type Trace = Vec<(PoseFrame, Vec<VelocityCommand>, Vec<AttentionReport>)>;

    fn trace(scenario: &Scenario, threads: usize) -> Trace {
        trace_of(Simulation::new(scenario).with_threads(threads).unwrap())
    }

    fn trace_of(mut sim: Simulation) -> Trace {
        let mut out = Vec::new();
        sim.run(|v| -> Result<(), AgentError> {
            out.push((v.frame.clone(), v.commands.to_vec(), v.reports.to_vec()));
            Ok(())
        })
        .unwrap();
        out
    }

    #[test]
    fn a_run_is_the_same_on_one_thread_as_on_three() {
        for model in ["disc", "point"] {
            let text = format!(
                "agents = 150\nduration = 1.0\nseed = 9\n[initial]\nside = 8.2\n[render]\nmodel = \"{model}\"\n"
            );
            let s = Scenario::from_toml_str(&text, "t.toml").unwrap();
            let (one, three) = (trace(&s, 1), trace(&s, 3));
            assert_eq!(one.len(), 21);
            assert_eq!(one, three, "{model}");
            assert_eq!(Simulation::new(&s).with_threads(3).unwrap().threads(), 3);
        }
    }

    #[test]
    fn neighbourhoods_found_once_decide_as_each_agent_filtering_the_whole_frame() {
        for model in ["disc", "point"] {
            let text = format!(
                "agents = 150\nduration = 1.0\nseed = 4\n[initial]\nside = 8.2\n[render]\nmodel = \"{model}\"\n[sensing]\nrange = 1.5\n"
            );
            let s = Scenario::from_toml_str(&text, "t.toml").unwrap();
            let near = trace(&s, 3);
            let mut whole = Simulation::new(&s);
            whole.range = None;
            let whole = trace_of(whole);
            assert_eq!(near, whole, "{model}");
            // And the range matters here: without it the same swarm moves otherwise.
            let mut unlimited = s.clone();
            unlimited.sensing.range = None;
            assert_ne!(trace(&unlimited, 1), near, "{model}");
        }
    }
}
