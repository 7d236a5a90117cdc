//! The world process's loops (feature `runtime`): [`run`] publishes every tick's raw poses as
//! one frame, collects each live agent's command and attention report, moves the agents, and
//! records the run directory (the same files as `stmr sim`).
//!
//! - [`Clock::Lockstep`]: tick k's frame out, wait for every live agent's tick-k command (or the
//!   deadline), integrate, next tick. Deterministic: bit-identical to `stmr sim`.
//! - [`Clock::Realtime`] and [`Clock::Relay`]: one fixed-rate loop against the wall clock
//!   (`realtime.rs`), with what moves the agents behind one small trait: simulated unicycles that
//!   integrate each agent's latest command under a watchdog (`sim.rs`), or real robots whose ROS 2
//!   odometry makes the frames and to which each command is forwarded as it arrives (`relay.rs`).
//!
//! The caller owns the session and the shutdown future, so a test can run a world inside its
//! own process next to its agents and monitor.

pub mod inbound;
mod lockstep;
mod presence;
mod realtime;
mod relay;
mod sim;

use std::collections::BTreeMap;
use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use stmr_config::Scenario;
use stmr_config::fleet::Fleet;
use stmr_net::{NetError, ZenohContext, collect_drops};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{Key, KeyError, Role, Swarm};
use stmr_proto::{AgentId, ClockMode, ClockTick, CodecError, PoseFrame, encode};
use stmr_rundir::{Event, Latency, Recorder, RunDirError, RuntimeSummary, Summary};
use tokio::sync::mpsc::UnboundedReceiver;
use tracing::{info, warn};
use zenoh::Session;
use zenoh::qos::CongestionControl;

use inbound::{Inbound, declare};

/// How long the world waits at the end of a run for every process's drop counters.
pub const DROPS_TIMEOUT: Duration = Duration::from_secs(2);

/// How the world keeps time.
#[derive(Debug, Clone)]
pub enum Clock {
    /// Wait for every live agent's command of each tick, at most `deadline`.
    Lockstep { deadline: Duration },
    /// Integrate at 1/dt against the wall clock; a command older than `watchdog` becomes a stop.
    Realtime { watchdog: Duration },
    /// Real robots of `fleet`, at 1/dt; a robot whose agent is silent for `watchdog` is stopped.
    Relay { fleet: Box<Fleet>, watchdog: Duration },
}

impl Clock {
    fn mode(&self) -> ClockMode {
        match self {
            Self::Lockstep { .. } => ClockMode::Lockstep,
            Self::Realtime { .. } => ClockMode::Realtime,
            Self::Relay { .. } => ClockMode::Relay,
        }
    }
}

/// What the world loop needs besides its session.
#[derive(Debug, Clone)]
pub struct Options {
    pub swarm: Swarm,
    /// The scenario as run (seed and overrides applied).
    pub scenario: Scenario,
    /// The run directory.
    pub out: PathBuf,
    pub clock: Clock,
    /// How long to wait for every agent (and robot, and the monitor with `wait_monitor`)
    /// before tick 0.
    pub start_timeout: Duration,
    /// Do not start before a monitor is present.
    pub wait_monitor: bool,
}

/// Why the world loop stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    #[error(transparent)]
    Key(#[from] KeyError),
    #[error("encoding: {0}")]
    Codec(#[from] CodecError),
    /// Stopped by the shutdown signal; the run directory (with `summary.json`) is complete up
    /// to `tick`.
    #[error("interrupted at tick {tick}{}", if *.relay { " (every robot was sent zero velocity; the run directory is complete up to it)" } else { "" })]
    Interrupted { tick: u64, relay: bool },
    #[error("no odometry from robot(s) {robots:?} within {timeout_s} s: check their bridges and namespaces")]
    NoOdometry { robots: Vec<u32>, timeout_s: f64 },
    #[error("inbound channel closed")]
    ChannelClosed,
}

/// The run's events, as they happen, and how many of them the run log has.
#[derive(Debug, Default)]
struct Events {
    list: Vec<Event>,
    logged: usize,
}

impl Events {
    fn push(&mut self, tick: u64, agent: AgentId, kind: &str, detail: impl Into<String>) {
        let detail = detail.into();
        info!(tick, agent, kind, %detail, "agent event");
        self.list.push(Event { tick, agent, kind: kind.to_owned(), detail });
    }

    /// Write the events not yet in the run log.
    fn flush(&mut self, recorder: &mut Recorder) -> Result<(), RunDirError> {
        for e in &self.list[self.logged..] {
            recorder.event(e)?;
        }
        self.logged = self.list.len();
        Ok(())
    }
}

/// The world's publications.
struct Outputs {
    frame: zenoh::pubsub::Publisher<'static>,
    clock: zenoh::pubsub::Publisher<'static>,
    mode: ClockMode,
    ticks: u64,
    dt: f64,
}

impl Outputs {
    /// The clock, then the frame, of `f.tick`.
    async fn publish(&self, f: &PoseFrame) -> Result<(), RunError> {
        let clock = ClockTick {
            tick: f.tick,
            stamp: f.stamp,
            dt: self.dt,
            mode: self.mode,
            ticks: Some(self.ticks),
            finished: false,
        };
        self.clock.put(encode(&clock)?).await.context("publishing the clock")?;
        self.frame.put(encode(f)?).await.context("publishing the frame")?;
        Ok(())
    }

    /// The last clock message: the run is over (agents with `exit_when_done` leave).
    async fn finished(&self, tick: u64, stamp: f64) -> Result<(), RunError> {
        let clock = ClockTick { tick, stamp, dt: self.dt, mode: self.mode, ticks: Some(self.ticks), finished: true };
        self.clock.put(encode(&clock)?).await.context("publishing the clock")?;
        Ok(())
    }
}

/// Everything a run loop works with.
struct Ctx<'a> {
    scenario: &'a Scenario,
    outputs: &'a Outputs,
    rx: &'a mut UnboundedReceiver<Inbound>,
    recorder: &'a mut Recorder,
    events: &'a mut Events,
    drops: &'a SharedDrops,
}

/// How a run loop ended.
#[derive(Debug)]
struct Ending {
    /// The last tick reached (the one interrupted, when `interrupted`).
    tick: u64,
    /// Stamp of `tick`.
    stamp: f64,
    interrupted: bool,
    latency: Option<Latency>,
    /// An error that ended the loop after the run had started: the run directory is still
    /// finished before it is returned.
    error: Option<RunError>,
}

/// Ticks of `dt` within `span` (at least 1).
fn ticks_within(span: Duration, dt: f64) -> u64 {
    // Both are finite and positive (a validated scenario, a Duration); the ratio fits.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (span.as_secs_f64() / dt).ceil() as u64;
    n.max(1)
}

/// Run the world on `session` until the run ends or `shutdown` resolves. The session stays
/// open: the caller closes it. Whatever ends a started run, its directory is finished
/// (`summary.json` included), and the relay's robots are sent zero velocity first.
pub async fn run(session: &Session, options: Options, shutdown: impl Future<Output = ()>) -> Result<Summary, RunError> {
    let started = Instant::now();
    let Options { swarm, scenario, out, clock, start_timeout, wait_monitor } = options;
    let mode = clock.mode();
    let fleet = match &clock {
        Clock::Relay { fleet, .. } => Some(fleet.as_ref()),
        _ => None,
    };
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let drops = SharedDrops::default();
    let _inputs = declare(session, &swarm, &scenario, fleet, &tx, &drops).await?;
    let block = CongestionControl::Block;
    let outputs = Outputs {
        frame: session
            .declare_publisher(swarm.writer_key(Role::World, Key::Frame)?)
            .congestion_control(block)
            .await
            .context("declaring the frame publisher")?,
        clock: session
            .declare_publisher(swarm.writer_key(Role::World, Key::Clock)?)
            .congestion_control(block)
            .await
            .context("declaring the clock publisher")?,
        mode,
        ticks: scenario.ticks(),
        dt: scenario.dt,
    };
    let _token = session
        .liveliness()
        .declare_token(swarm.writer_key(Role::World, Key::AliveWorld)?)
        .await
        .context("declaring liveliness")?;
    let writer = if fleet.is_some() { "stmr-world relay" } else { "stmr-world" };
    let mut recorder = Recorder::create(&out, &scenario, Some(mode), writer)?;
    let mut events = Events::default();
    tokio::pin!(shutdown);
    let ctx = Ctx {
        scenario: &scenario,
        outputs: &outputs,
        rx: &mut rx,
        recorder: &mut recorder,
        events: &mut events,
        drops: &drops,
    };
    let ready_by = tokio::time::Instant::now() + start_timeout;
    info!(agents = scenario.agents, swarm = %swarm, out = %out.display(), ?mode, "world waiting for the swarm");
    let ending = match &clock {
        Clock::Lockstep { deadline } => lockstep::run(ctx, *deadline, ready_by, wait_monitor, &mut shutdown).await?,
        Clock::Realtime { watchdog } => {
            let backend = sim::Sim::new(&scenario, *watchdog);
            let window = ticks_within(*watchdog, scenario.dt);
            realtime::run(ctx, backend, window, ready_by, wait_monitor, &mut shutdown).await?
        }
        Clock::Relay { fleet, watchdog } => {
            let backend = relay::Relay::new(session, fleet, *watchdog, start_timeout, started).await?;
            let window = ticks_within(*watchdog, scenario.dt);
            realtime::run(ctx, backend, window, ready_by, wait_monitor, &mut shutdown).await?
        }
    };
    // Every process's drop counters, asked for while they are all still up (they stop once the
    // world has gone); the world's own are taken last, so they include bad replies.
    let mut drops_by = collect_drops(session, &swarm, scenario.agents, DROPS_TIMEOUT, &drops).await;
    drops_by.insert("world".to_owned(), drops.snapshot().by_reason());
    if let Err(e) = outputs.finished(ending.tick, ending.stamp).await {
        warn!(error = %e, "could not publish the final clock");
    }
    events.flush(&mut recorder)?;
    let dropped_total = drops_by.values().flat_map(BTreeMap::values).sum();
    let runtime = RuntimeSummary { mode, events: events.list, drops: drops_by, dropped_total, latency: ending.latency };
    let summary = recorder.finish(&scenario, started.elapsed().as_secs_f64(), Some(runtime))?;
    info!(ticks = summary.ticks, wall = summary.wall_seconds, drops = dropped_total, "world finished");
    if let Some(e) = ending.error {
        return Err(e);
    }
    if ending.interrupted {
        return Err(RunError::Interrupted { tick: ending.tick, relay: fleet.is_some() });
    }
    Ok(summary)
}
