//! The world's run loops.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::path::Path;
use std::pin::Pin;
use std::time::Instant;

use anyhow::anyhow;
use stmr_config::Scenario;
use stmr_net::{collect_drops, seconds, shutdown_signal};
use stmr_proto::keys::{Key, Swarm};
use stmr_proto::{AgentId, AttentionReport, ClockMode, ClockTick, VelocityCommand, encode};
use stmr_rundir::{Event, Latency, Recorder, RuntimeSummary};
use stmr_world::World;
use tokio::sync::mpsc::{UnboundedReceiver, unbounded_channel};
use tracing::{info, warn};
use zenoh::Session;
use zenoh::qos::CongestionControl;

use crate::Args;
use stmr_proto::drops::SharedDrops;

use crate::net::{Inbound, declare};

/// How long the world waits at the end of a run for every process's drop counters.
pub const DROPS_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// Presence of the agents as the world sees it.
#[derive(Debug, Default)]
struct Presence {
    /// Liveliness token present.
    alive: BTreeSet<AgentId>,
    /// Declared lost (gone, or missed a deadline): stopped, and not waited for.
    lost: BTreeSet<AgentId>,
    /// Ever seen (a first appearance is a join, a later one a rejoin).
    seen: BTreeSet<AgentId>,
    monitor: bool,
    events: Vec<Event>,
    /// How many of `events` are in the run log.
    logged: usize,
}

impl Presence {
    fn event(&mut self, tick: u64, agent: AgentId, kind: &str, detail: impl Into<String>) {
        let detail = detail.into();
        info!(tick, agent, kind, %detail, "agent event");
        self.events.push(Event { tick, agent, kind: kind.to_owned(), detail });
    }

    fn alive_changed(&mut self, tick: u64, agent: AgentId, up: bool) {
        if up {
            if self.alive.insert(agent) {
                let kind = if self.seen.insert(agent) { "joined" } else { "rejoined" };
                self.lost.remove(&agent);
                self.event(tick, agent, kind, "liveliness token appeared");
            }
        } else if self.alive.remove(&agent) && self.lost.insert(agent) {
            self.event(tick, agent, "lost", "liveliness token gone; stopped");
        }
    }

    /// Write the events not yet in the run log.
    fn log_new_events(&mut self, recorder: &mut Recorder) -> anyhow::Result<()> {
        for e in &self.events[self.logged..] {
            recorder.event(e)?;
        }
        self.logged = self.events.len();
        Ok(())
    }

    /// Agents the lockstep world waits for.
    fn expected(&self) -> Vec<AgentId> {
        self.alive.difference(&self.lost).copied().collect()
    }
}

struct Outputs {
    frame: zenoh::pubsub::Publisher<'static>,
    clock: zenoh::pubsub::Publisher<'static>,
}

impl Outputs {
    async fn publish(&self, world: &World, mode: ClockMode, ticks: u64, dt: f64) -> anyhow::Result<()> {
        let f = world.frame();
        let clock = ClockTick { tick: f.tick, stamp: f.stamp, dt, mode, ticks: Some(ticks), finished: false };
        self.clock.put(encode(&clock)?).await.map_err(|e| anyhow!("publishing clock: {e}"))?;
        self.frame.put(encode(f)?).await.map_err(|e| anyhow!("publishing frame: {e}"))?;
        Ok(())
    }

    async fn finished(&self, world: &World, mode: ClockMode, ticks: u64, dt: f64) -> anyhow::Result<()> {
        let f = world.frame();
        let clock = ClockTick { tick: f.tick, stamp: f.stamp, dt, mode, ticks: Some(ticks), finished: true };
        self.clock.put(encode(&clock)?).await.map_err(|e| anyhow!("publishing clock: {e}"))
    }
}

pub async fn run(args: &Args, session: &Session, swarm: &Swarm, scenario: &Scenario, out: &Path) -> anyhow::Result<()> {
    let start = Instant::now();
    let (tx, mut rx) = unbounded_channel();
    let drops = SharedDrops::default();
    let _inputs = declare(session, swarm, scenario, &tx, &drops).await?;
    let block = CongestionControl::Block;
    let err = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let outputs = Outputs {
        frame: session.declare_publisher(swarm.key(Key::Frame)).congestion_control(block).await.map_err(err)?,
        clock: session.declare_publisher(swarm.key(Key::Clock)).congestion_control(block).await.map_err(err)?,
    };
    let _token = session.liveliness().declare_token(swarm.key(Key::AliveWorld)).await.map_err(err)?;
    let mode = if args.realtime { ClockMode::Realtime } else { ClockMode::Lockstep };
    let mut recorder = Recorder::create(out, scenario, Some(mode), "stmr-world")?;
    let mut presence = Presence::default();
    let shutdown = shutdown_signal(args.parent_watch);
    tokio::pin!(shutdown);

    // Wait for the swarm to assemble.
    let n = scenario.agents as usize;
    let ready_by =
        tokio::time::Instant::now() + seconds("--start-timeout", args.start_timeout).map_err(|e| anyhow!(e))?;
    info!(agents = n, swarm = %swarm, out = %out.display(), "world waiting for agents");
    while presence.alive.len() < n || (args.wait_monitor && !presence.monitor) {
        tokio::select! {
            () = &mut shutdown => anyhow::bail!("interrupted before the run started"),
            m = tokio::time::timeout_at(ready_by, rx.recv()) => match m {
                Ok(Some(Inbound::Agent { agent, up })) => presence.alive_changed(0, agent, up),
                Ok(Some(Inbound::Monitor { up })) => presence.monitor = up,
                Ok(Some(_)) => {}
                Ok(None) => anyhow::bail!("inbound channel closed"),
                Err(_) => {
                    warn!(present = presence.alive.len(), expected = n, "start timeout: running with the agents present");
                    break;
                }
            },
        }
    }
    for agent in 0..scenario.agents {
        if !presence.alive.contains(&agent) {
            presence.lost.insert(agent);
            presence.event(0, agent, "lost", "absent at start; stopped");
        }
    }

    let mut world = World::new(scenario, scenario.seed);
    let l = Loop {
        args,
        scenario,
        world: &mut world,
        outputs: &outputs,
        rx: &mut rx,
        presence: &mut presence,
        recorder: &mut recorder,
        shutdown: &mut shutdown,
    };
    let latency = match mode {
        ClockMode::Realtime => Some(realtime(l).await?),
        _ => {
            lockstep(l).await?;
            None
        }
    };
    // Every process's drop counters, asked for while they are all still up (they stop once the
    // world has gone); the world's own are taken last, so they include bad replies.
    let mut drops_by = collect_drops(session, swarm, scenario.agents, DROPS_TIMEOUT, &drops).await;
    drops_by.insert("world".to_owned(), drops.snapshot().by_reason());
    outputs.finished(&world, mode, scenario.ticks(), scenario.dt).await?;
    let dropped_total = drops_by.values().flat_map(BTreeMap::values).sum();
    let runtime = RuntimeSummary { mode, events: presence.events, drops: drops_by, dropped_total, latency };
    let summary = recorder.finish(scenario, start.elapsed().as_secs_f64(), Some(runtime))?;
    info!(ticks = summary.ticks, wall = summary.wall_seconds, "world finished");
    Ok(())
}

/// Everything a run loop works with, borrowed from [`run`].
struct Loop<'a, 'p, S> {
    args: &'a Args,
    scenario: &'a Scenario,
    world: &'a mut World,
    outputs: &'a Outputs,
    rx: &'a mut UnboundedReceiver<Inbound>,
    presence: &'a mut Presence,
    recorder: &'a mut Recorder,
    shutdown: &'a mut Pin<&'p mut S>,
}

/// Whether agent `a` needs nothing more for this tick: it has sent both its command and its
/// report, or it (re)joined after the frame went out.
fn answered(
    late: &BTreeSet<AgentId>,
    cmds: &BTreeMap<AgentId, VelocityCommand>,
    reports: &BTreeMap<AgentId, AttentionReport>,
    a: AgentId,
) -> bool {
    late.contains(&a) || (cmds.contains_key(&a) && reports.contains_key(&a))
}

/// Lockstep: publish tick k, wait for every expected agent (or the deadline), record tick k
/// and, unless it is the last, integrate to k + 1.
async fn lockstep<S: Future<Output = ()>>(l: Loop<'_, '_, S>) -> anyhow::Result<()> {
    let Loop { args, scenario, world, outputs, rx, presence, recorder, shutdown } = l;
    let ticks = scenario.ticks();
    loop {
        let k = world.frame().tick;
        outputs.publish(world, ClockMode::Lockstep, ticks, scenario.dt).await?;
        let deadline = tokio::time::Instant::now() + args.deadline();
        let mut cmds: BTreeMap<AgentId, VelocityCommand> = BTreeMap::new();
        let mut reports: BTreeMap<AgentId, AttentionReport> = BTreeMap::new();
        // Agents that (re)appear during tick k missed its frame: they are waited for from k + 1.
        let mut late = BTreeSet::new();
        loop {
            if presence.expected().iter().all(|a| answered(&late, &cmds, &reports, *a)) {
                break;
            }
            let msg = tokio::select! {
                () = &mut *shutdown => anyhow::bail!("interrupted at tick {k}"),
                m = tokio::time::timeout_at(deadline, rx.recv()) => m,
            };
            match msg {
                Err(_) => break,
                Ok(None) => anyhow::bail!("inbound channel closed"),
                Ok(Some(Inbound::Cmd { cmd, .. })) if cmd.tick == k => {
                    if presence.lost.remove(&cmd.agent) && presence.alive.contains(&cmd.agent) {
                        presence.event(k, cmd.agent, "rejoined", "answered again");
                    }
                    cmds.insert(cmd.agent, cmd);
                }
                Ok(Some(Inbound::Attention(a))) if a.tick == k => {
                    reports.insert(a.agent, a);
                }
                Ok(Some(Inbound::Cmd { .. } | Inbound::Attention(_))) => {} // another tick's: stale
                Ok(Some(Inbound::Agent { agent, up })) => {
                    let was = presence.alive.contains(&agent);
                    presence.alive_changed(k, agent, up);
                    if up && !was {
                        late.insert(agent);
                    }
                }
                Ok(Some(Inbound::Monitor { up })) => presence.monitor = up,
            }
        }
        for a in presence.expected() {
            if !answered(&late, &cmds, &reports, a) {
                presence.lost.insert(a);
                presence.event(
                    k,
                    a,
                    "lost",
                    format!("no command for tick {k} within {} ms; stopped", args.deadline_ms),
                );
            }
        }
        let reports: Vec<AttentionReport> = reports.into_values().collect();
        let applied: Vec<VelocityCommand> = cmds.values().copied().collect();
        recorder.record(world.frame(), world.time_of(k), &applied, &reports)?;
        presence.log_new_events(recorder)?;
        if k >= ticks {
            return Ok(());
        }
        world.step(|id| cmds.get(&id).copied());
    }
}

/// Fixed-rate integration with each agent's latest command.
async fn realtime<S: Future<Output = ()>>(l: Loop<'_, '_, S>) -> anyhow::Result<Latency> {
    let Loop { args, scenario, world, outputs, rx, presence, recorder, shutdown } = l;
    let ticks = scenario.ticks();
    let period = seconds("dt", scenario.dt).map_err(|e| anyhow!(e))?;
    let mut interval = tokio::time::interval(period);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    interval.tick().await;
    let mut latest: BTreeMap<AgentId, (VelocityCommand, Instant)> = BTreeMap::new();
    let mut reports: BTreeMap<AgentId, AttentionReport> = BTreeMap::new();
    let mut stale: BTreeSet<AgentId> = BTreeSet::new();
    let mut latencies: Vec<f64> = Vec::new();
    let (mut missed, mut late_world) = (0u64, 0u64);
    outputs.publish(world, ClockMode::Realtime, ticks, scenario.dt).await?;
    let mut published = Instant::now();
    loop {
        let k = world.frame().tick;
        tokio::select! {
            () = &mut *shutdown => anyhow::bail!("interrupted at tick {k}"),
            scheduled = interval.tick() => {
                // `tick` returns the scheduled instant; a loop that starts a period late missed it.
                if tokio::time::Instant::now().saturating_duration_since(scheduled) > period {
                    late_world += 1;
                }
                let wall = Instant::now();
                let mut commands = BTreeMap::new();
                for agent in 0..scenario.agents {
                    let fresh = latest.get(&agent).filter(|(_, at)| wall.duration_since(*at) <= args.watchdog());
                    match fresh {
                        Some((c, _)) => {
                            if c.tick != k && presence.alive.contains(&agent) {
                                missed += 1;
                            }
                            stale.remove(&agent);
                            commands.insert(agent, *c);
                        }
                        None => {
                            if presence.alive.contains(&agent) {
                                missed += 1;
                            }
                            if latest.contains_key(&agent) && stale.insert(agent) {
                                presence.event(k, agent, "watchdog", format!("no command for {} ms; stopped", args.watchdog_ms));
                            }
                        }
                    }
                }
                let tick_reports: Vec<AttentionReport> = reports.values().filter(|r| r.tick == k).cloned().collect();
                let applied: Vec<VelocityCommand> = commands.values().copied().collect();
                recorder.record(world.frame(), world.time_of(k), &applied, &tick_reports)?;
                presence.log_new_events(recorder)?;
                if k >= ticks {
                    break;
                }
                world.step(|id| commands.get(&id).copied());
                outputs.publish(world, ClockMode::Realtime, ticks, scenario.dt).await?;
                published = Instant::now();
            }
            m = rx.recv() => match m {
                None => anyhow::bail!("inbound channel closed"),
                Some(Inbound::Cmd { cmd, at }) => {
                    if cmd.tick == k {
                        latencies.push(at.saturating_duration_since(published).as_secs_f64() * 1e3);
                    }
                    if latest.get(&cmd.agent).is_none_or(|(c, _)| cmd.tick >= c.tick) {
                        latest.insert(cmd.agent, (cmd, at));
                    }
                }
                Some(Inbound::Attention(a)) => {
                    if reports.get(&a.agent).is_none_or(|r| a.tick >= r.tick) {
                        reports.insert(a.agent, a);
                    }
                }
                Some(Inbound::Agent { agent, up }) => {
                    presence.alive_changed(k, agent, up);
                    if !up {
                        // Stop it now rather than at the watchdog.
                        latest.remove(&agent);
                    }
                }
                Some(Inbound::Monitor { up }) => presence.monitor = up,
            },
        }
    }
    Ok(Latency::from_samples(latencies, missed, late_world))
}
