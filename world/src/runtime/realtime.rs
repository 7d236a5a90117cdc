//! The one real-time loop, for simulated unicycles and for real robots alike: at every period
//! of 1/dt, close tick k (record its frame with the commands applied over it and the reports of
//! its decisions), move to tick k + 1 and publish its frame. What "moving" means is the
//! [`Backend`]'s business: integrating the latest commands (`sim.rs`) or sampling the robots'
//! latest odometry (`relay.rs`), which also forwards each command to its robot as it arrives.

use std::collections::{BTreeMap, VecDeque};
use std::future::Future;
use std::pin::Pin;
use std::time::Instant;

use stmr_proto::drops::SharedDrops;
use stmr_proto::{AgentId, AttentionReport, PoseFrame, VelocityCommand};
use stmr_ros2::Odometry;
use stmr_rundir::LatencyHistogram;
use tokio::sync::mpsc::Receiver;

use super::conflicts::{Commands, Seen};
use super::inbound::{Inbound, dropped};
use super::{Ctx, Ending, Events, RunError, unwanted};
use stmr_config::Scenario;

/// What moves the agents in real time.
pub(super) trait Backend {
    /// Wait until the swarm has assembled (or `ready_by`). `Ok(false)` when `shutdown` came
    /// first.
    #[allow(clippy::too_many_arguments)]
    async fn assemble<S: Future<Output = ()>>(
        &mut self,
        scenario: &Scenario,
        rx: &mut Receiver<Inbound>,
        events: &mut Events,
        ready_by: tokio::time::Instant,
        wait_monitor: bool,
        shutdown: &mut Pin<&mut S>,
    ) -> Result<bool, RunError>;

    /// The frame of tick 0.
    async fn start(&mut self, events: &mut Events) -> PoseFrame;

    /// Agent `cmd.agent`'s command arrived at `at`, during tick `k`. Whether it was taken (a
    /// taken command of tick k counts for the pose-to-command latency).
    async fn command(
        &mut self,
        k: u64,
        cmd: VelocityCommand,
        at: Instant,
        events: &mut Events,
        drops: &SharedDrops,
    ) -> bool;

    /// An agent's liveliness token appeared or went.
    async fn presence(&mut self, k: u64, agent: AgentId, up: bool, events: &mut Events);

    /// A robot's odometry.
    fn odometry(&mut self, robot: usize, odom: Box<Odometry>, at: Instant);

    /// Tick `k` is over: the commands applied over it, and how many agent-ticks were missed.
    fn close(&mut self, k: u64, events: &mut Events) -> (Vec<VelocityCommand>, u64);

    /// Move from tick `k` to k + 1 (with the commands of [`Backend::close`]) and return its frame.
    async fn advance(&mut self, k: u64, applied: &[VelocityCommand], events: &mut Events) -> PoseFrame;

    /// The run is over, for whatever reason.
    async fn stop_all(&mut self);
}

/// Run `backend` in real time. Commands and reports are taken only for ticks within `window`
/// before the current one (the watchdog's reach), so none can be held against later ones.
pub(super) async fn run<B: Backend, S: Future<Output = ()>>(
    ctx: Ctx<'_>,
    mut backend: B,
    window: u64,
    ready_by: tokio::time::Instant,
    wait_monitor: bool,
    shutdown: &mut Pin<&mut S>,
) -> Result<Ending, RunError> {
    let Ctx { scenario, outputs, rx, recorder, events, drops, .. } = ctx;
    let assembled = backend.assemble(scenario, rx, events, ready_by, wait_monitor, shutdown).await;
    let assembled = match assembled {
        Ok(a) => a,
        Err(e) => {
            backend.stop_all().await;
            return Err(e);
        }
    };
    let ticks = scenario.ticks();
    let dt = scenario.dt;
    let mut ending = Ending { tick: 0, stamp: 0.0, interrupted: !assembled, latency: None, error: None };
    // One sample per agent-tick for as long as the run goes: binned, in bounded memory.
    let mut latencies = LatencyHistogram::default();
    let (mut missed, mut late_world) = (0u64, 0u64);
    if assembled {
        let period = stmr_net::seconds("dt", dt)?;
        let mut interval = tokio::time::interval(period);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        interval.tick().await;
        let mut frame = backend.start(events).await;
        let mut reports: BTreeMap<AgentId, AttentionReport> = BTreeMap::new();
        // When each frame still within the watchdog's reach went out: a late command's latency
        // is measured from its own frame (a command that was never on time is still recorded).
        let mut published: VecDeque<(u64, Instant)> = VecDeque::with_capacity(window as usize + 2);
        published.push_back((frame.tick, Instant::now()));
        // The newest tick each agent's latency was taken for (ids are the run's own: < N).
        let mut timed: BTreeMap<AgentId, u64> = BTreeMap::new();
        // The first command of each agent-tick within the watchdog's reach (and one tick ahead).
        let mut seen = Commands::new(window + 1);
        let result = async {
            outputs.publish(&frame).await?;
            loop {
                let k = frame.tick;
                tokio::select! {
                    () = &mut *shutdown => return Ok(true),
                    scheduled = interval.tick() => {
                        // `tick` returns the scheduled instant; a loop that starts a period late missed it.
                        if tokio::time::Instant::now().saturating_duration_since(scheduled) > period {
                            late_world += 1;
                        }
                        let (applied, missed_k) = backend.close(k, events);
                        missed += missed_k;
                        let tick_reports: Vec<AttentionReport> =
                            reports.values().filter(|r| r.tick == k).cloned().collect();
                        recorder.record(&frame, k as f64 * dt, &applied, &tick_reports)?;
                        events.flush(recorder)?;
                        if k >= ticks {
                            return Ok(false);
                        }
                        frame = backend.advance(k, &applied, events).await;
                        seen.advance(frame.tick);
                        outputs.publish(&frame).await?;
                        if published.len() > window as usize {
                            published.pop_front();
                        }
                        published.push_back((frame.tick, Instant::now()));
                    }
                    m = rx.recv() => match m {
                        None => return Err(RunError::ChannelClosed),
                        // Decided on a frame not yet published: forged, or decided on a forged
                        // frame (only an agent's parting stop says k + 1 before frame k + 1 is
                        // out). Or older than the watchdog: no use. Either way it cannot take the
                        // place of the agent's real commands.
                        Some(Inbound::Cmd { cmd, attention, .. })
                            if cmd.tick > k + 1
                                || (cmd.tick == k + 1 && (attention.is_some() || cmd.v != 0.0 || cmd.omega != 0.0))
                                || cmd.tick.saturating_add(window) < k =>
                        {
                                                        dropped(drops, "cmd", unwanted(cmd.tick, k), &format!("agent {} tick {} at tick {k}", cmd.agent, cmd.tick));
                        }
                        // Beyond the limits every agent saturates to: no agent's, refused.
                        Some(Inbound::Cmd { cmd, .. }) if !scenario.limits.within(cmd.v, cmd.omega) => {
                            let detail = format!("agent {} tick {}: v {} ω {}", cmd.agent, cmd.tick, cmd.v, cmd.omega);
                            dropped(drops, "cmd", "out-of-limits", &detail);
                        }
                        // The first command of an agent-tick is the one used; the same one again
                        // is a repeat, another one a conflict.
                        Some(Inbound::Cmd { cmd, attention, at, bytes }) => match seen.check(cmd.agent, cmd.tick, &bytes) {
                            Seen::Conflict => events.command_conflict(drops, k, cmd.agent, cmd.tick),
                            Seen::Again => {}
                            Seen::First => {
                                let taken = backend.command(k, cmd, at, events, drops).await;
                                // Each agent-tick's first command only (the relay's repeats are
                                // refused, and the simulator keeps the newest).
                                if taken
                                    && let Some((_, sent)) = published.iter().find(|(t, _)| *t == cmd.tick)
                                    && timed.get(&cmd.agent).is_none_or(|t| cmd.tick > *t)
                                {
                                    timed.insert(cmd.agent, cmd.tick);
                                    latencies.record(at.saturating_duration_since(*sent).as_secs_f64() * 1e3);
                                }
                                if let Some(a) = attention
                                    && reports.get(&a.agent).is_none_or(|r| a.tick >= r.tick)
                                {
                                    reports.insert(a.agent, a);
                                }
                            }
                        },
                        Some(Inbound::Agent { agent, up }) => backend.presence(k, agent, up, events).await,
                        Some(Inbound::Odometry { robot, odom, at }) => backend.odometry(robot, odom, at),
                        Some(Inbound::Monitor { .. }) => {}
                        Some(Inbound::ForgedFrame { tick }) => events.forged_frame(drops, k, tick),
                    },
                }
                events.flush(recorder)?;
            }
        }
        .await;
        ending.tick = frame.tick;
        ending.stamp = frame.stamp;
        match result {
            Ok(interrupted) => ending.interrupted = interrupted,
            Err(e) => ending.error = Some(e),
        }
        ending.latency = Some(latencies.finish(missed, late_world));
    }
    // Whatever ended the run: every robot gets zero velocity first.
    backend.stop_all().await;
    Ok(ending)
}
