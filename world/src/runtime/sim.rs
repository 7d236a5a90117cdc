//! Simulated unicycles in real time: each agent's latest command drives it, under a watchdog
//! (a command older than the limit becomes a stop); and the start-up wait of the simulated
//! world, shared with lockstep.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::pin::Pin;
use std::time::{Duration, Instant};

use stmr_config::Scenario;
use stmr_proto::drops::SharedDrops;
use stmr_proto::{AgentId, PoseFrame, VelocityCommand};
use stmr_ros2::Odometry;
use tokio::sync::mpsc::Receiver;
use tracing::{info, warn};

use super::inbound::Inbound;
use super::presence::Presence;
use super::realtime::Backend;
use super::{Events, RunError};
use crate::World;

/// How often the start-up wait says what it is waiting for.
pub(super) const NOTE_EVERY: Duration = Duration::from_secs(5);

/// `[0, 1, 2, …]`, at most 10 ids.
pub(super) fn short_list(ids: &[AgentId]) -> String {
    let shown: Vec<String> = ids.iter().take(10).map(ToString::to_string).collect();
    let more = if ids.len() > 10 { format!(", … ({} in all)", ids.len()) } else { String::new() };
    format!("[{}{more}]", shown.join(", "))
}

/// Wait for every agent (and the monitor, with `wait_monitor`) until `ready_by`; the absent are
/// lost from tick 0. `Ok(false)` when `shutdown` came first.
/// How long tick 0 waits after the swarm has assembled.
const SETTLE: Duration = Duration::from_millis(100);

pub(super) async fn assemble<S: Future<Output = ()>>(
    scenario: &Scenario,
    rx: &mut Receiver<Inbound>,
    events: &mut Events,
    presence: &mut Presence,
    ready_by: tokio::time::Instant,
    wait_monitor: bool,
    shutdown: &mut Pin<&mut S>,
) -> Result<bool, RunError> {
    let n = scenario.agents as usize;
    let mut monitor = false;
    let started = tokio::time::Instant::now();
    let mut note = started + NOTE_EVERY;
    while presence.alive.len() < n || (wait_monitor && !monitor) {
        tokio::select! {
            () = &mut *shutdown => return Ok(false),
            () = tokio::time::sleep_until(note), if note < ready_by => {
                note += NOTE_EVERY;
                let missing: Vec<AgentId> = (0..scenario.agents).filter(|a| !presence.alive.contains(a)).collect();
                info!(
                    present = presence.alive.len(),
                    expected = n,
                    monitor,
                    "still waiting for agents {} (and {}) before tick 0",
                    short_list(&missing),
                    if wait_monitor && !monitor { "a monitor" } else { "nothing else" }
                );
            }
            m = tokio::time::timeout_at(ready_by, rx.recv()) => match m {
                Ok(Some(Inbound::Agent { agent, up })) => presence.alive_changed(events, 0, agent, up),
                Ok(Some(Inbound::Monitor { up })) => monitor = up,
                Ok(Some(_)) => {}
                Ok(None) => return Err(RunError::ChannelClosed),
                Err(_) => {
                    if presence.alive.is_empty() {
                        let timeout_s = (ready_by - started).as_secs_f64().round();
                        return Err(RunError::NoAgents { expected: scenario.agents, timeout_s });
                    }
                    warn!(present = presence.alive.len(), expected = n, "start timeout: running with the agents present");
                    break;
                }
            },
        }
    }
    presence.absent_at_start(events, scenario.agents);
    // A process's liveliness token can reach the world a moment before the subscriptions it
    // declared first are routed to the world's publishers; tick 0's frame waits that moment out,
    // so that everyone present hears it (a monitor counts from tick 0, no agent misses it).
    tokio::time::sleep(SETTLE).await;
    Ok(true)
}

/// The simulated world in real time.
pub(super) struct Sim {
    world: World,
    agents: u32,
    watchdog: Duration,
    presence: Presence,
    /// Each agent's latest command and when it arrived.
    latest: BTreeMap<AgentId, (VelocityCommand, Instant)>,
    /// Agents stopped by the watchdog (reported once until they answer again).
    stale: BTreeSet<AgentId>,
}

impl Sim {
    pub fn new(scenario: &Scenario, watchdog: Duration) -> Self {
        Self {
            world: World::new(scenario, scenario.seed),
            agents: scenario.agents,
            watchdog,
            presence: Presence::default(),
            latest: BTreeMap::new(),
            stale: BTreeSet::new(),
        }
    }
}

impl Backend for Sim {
    async fn assemble<S: Future<Output = ()>>(
        &mut self,
        scenario: &Scenario,
        rx: &mut Receiver<Inbound>,
        events: &mut Events,
        ready_by: tokio::time::Instant,
        wait_monitor: bool,
        shutdown: &mut Pin<&mut S>,
    ) -> Result<bool, RunError> {
        assemble(scenario, rx, events, &mut self.presence, ready_by, wait_monitor, shutdown).await
    }

    async fn start(&mut self, _events: &mut Events) -> PoseFrame {
        self.world.frame().clone()
    }

    async fn command(
        &mut self,
        _k: u64,
        cmd: VelocityCommand,
        at: Instant,
        _events: &mut Events,
        _drops: &SharedDrops,
    ) -> bool {
        if self.latest.get(&cmd.agent).is_none_or(|(c, _)| cmd.tick >= c.tick) {
            self.latest.insert(cmd.agent, (cmd, at));
        }
        true
    }

    async fn presence(&mut self, k: u64, agent: AgentId, up: bool, events: &mut Events) {
        let was = self.presence.alive.contains(&agent);
        self.presence.alive_changed(events, k, agent, up);
        // Gone: stop it now rather than at the watchdog. Back: a new start, with nothing of its
        // last life (such as its parting stop command) held against it.
        if !up || !was {
            self.latest.remove(&agent);
            self.stale.remove(&agent);
        }
    }

    fn odometry(&mut self, _robot: usize, _odom: Box<Odometry>, _at: Instant) {}

    fn close(&mut self, k: u64, events: &mut Events) -> (Vec<VelocityCommand>, u64) {
        let wall = Instant::now();
        let mut missed = 0;
        let mut commands = Vec::new();
        for agent in 0..self.agents {
            let fresh = self.latest.get(&agent).filter(|(_, at)| wall.duration_since(*at) <= self.watchdog);
            let alive = self.presence.alive.contains(&agent);
            match fresh {
                Some((c, _)) => {
                    if c.tick != k && alive {
                        missed += 1;
                    }
                    self.stale.remove(&agent);
                    commands.push(*c);
                }
                None => {
                    if alive {
                        missed += 1;
                    }
                    // An agent that left was reported lost already (its last words, a stop
                    // command, may arrive after its liveliness token has gone).
                    if alive && self.latest.contains_key(&agent) && self.stale.insert(agent) {
                        let ms = self.watchdog.as_millis();
                        events.push(k, agent, "watchdog", format!("no command for {ms} ms; stopped"));
                    }
                }
            }
        }
        (commands, missed)
    }

    async fn advance(&mut self, _k: u64, applied: &[VelocityCommand], _events: &mut Events) -> PoseFrame {
        let by_agent: BTreeMap<AgentId, VelocityCommand> = applied.iter().map(|c| (c.agent, *c)).collect();
        self.world.step(|id| by_agent.get(&id).copied());
        self.world.frame().clone()
    }

    async fn stop_all(&mut self) {}
}
