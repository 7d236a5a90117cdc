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

pub mod conflicts;
pub mod fake_robots;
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
use stmr_proto::{AgentId, ClockMode, ClockTick, CodecError, FrameMsg, PoseFrame, RunId, encode};
use stmr_rundir::{Event, Latency, Recorder, RunDirError, RuntimeSummary, Summary};
use tokio::sync::mpsc::Receiver;
use tracing::{info, warn};
use zenoh::Session;
use zenoh::qos::CongestionControl;

use inbound::{Inbound, declare};

/// The priority of the control loop's messages (frames, clocks, commands): a queue of their
/// own on every link, so that a flood at the default priority cannot hold them up behind it.
pub const CONTROL: zenoh::qos::Priority = zenoh::qos::Priority::InteractiveHigh;

/// How long before an interrupt an agent's loss is taken to be the interrupt's doing.
const INTERRUPT_GRACE: Duration = Duration::from_secs(2);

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
    #[error(
        "interrupted at tick {tick}: ticks 0–{} are recorded{}",
        .tick.saturating_sub(1),
        if *.relay { "; every robot was sent zero velocity" } else { "" }
    )]
    Interrupted { tick: u64, relay: bool },
    #[error("no odometry from robot(s) {robots:?} within {timeout_s} s: check their bridges and namespaces")]
    NoOdometry { robots: Vec<u32>, timeout_s: f64 },
    /// Not one agent appeared before the start timeout: a run without agents measures nothing,
    /// and is most often a wrong `--swarm` or router.
    #[error(
        "none of the {expected} agents appeared within {timeout_s} s: are they running, connected to this router, with this --swarm?"
    )]
    NoAgents { expected: u32, timeout_s: f64 },
    #[error("inbound channel closed")]
    ChannelClosed,
    /// The run completed but was degraded; its directory is complete and says why too.
    #[error("run degraded: {}", .problems.join("; "))]
    Degraded { problems: Vec<String> },
}

/// Largest share of agent-ticks a healthy run may miss.
pub const MISSED_LIMIT: f64 = 0.01;
/// A run is never degraded by fewer missed agent-ticks than this (one late command in a short
/// run of one robot is not 1 % of anything that matters).
pub const MISSED_FLOOR: u64 = 3;

/// Why a run was degraded: agents lost and never back, more than [`MISSED_LIMIT`] (and at least
/// [`MISSED_FLOOR`]) of the
/// agent-ticks missed (`missed` counted by the real-time loop; in lockstep the ticks agents were
/// lost for), an interruption. Empty for a healthy run.
///
/// `interrupted` is the tick the run was interrupted at and how many ticks before it an agent may
/// have been lost to the same interrupt (a Ctrl-C reaches every process of the terminal at once):
/// those agents are not blamed.
fn problems(
    agents: u32,
    ticks: u64,
    events: &[Event],
    missed: Option<u64>,
    interrupted: Option<(u64, u64)>,
) -> Vec<String> {
    let mut out = Vec::new();
    if let Some((k, _)) = interrupted {
        out.push(format!("interrupted at tick {k}"));
    }
    // Each agent's state along the events: lost since (tick), or present.
    let mut lost_since: BTreeMap<AgentId, u64> = BTreeMap::new();
    let mut lost_ticks = 0u64;
    for e in events {
        match e.kind.as_str() {
            "lost" => {
                lost_since.entry(e.agent).or_insert(e.tick);
            }
            "joined" | "rejoined" | "resumed" => {
                if let Some(t) = lost_since.remove(&e.agent) {
                    lost_ticks += e.tick.saturating_sub(t);
                }
            }
            _ => {}
        }
    }
    for (agent, t) in &lost_since {
        if interrupted.is_some_and(|(k, grace)| *t + grace >= k) {
            continue;
        }
        out.push(format!("agent {agent} lost at tick {t} and never back"));
        lost_ticks += (ticks + 1).saturating_sub(*t);
    }
    let missed = missed.unwrap_or(lost_ticks);
    let total = u64::from(agents) * (ticks + 1);
    if total > 0 && missed >= MISSED_FLOOR && missed as f64 > MISSED_LIMIT * total as f64 {
        out.push(format!(
            "{missed} of {total} agent-ticks missed ({:.1} %, more than {:.0} %)",
            100.0 * missed as f64 / total as f64,
            100.0 * MISSED_LIMIT
        ));
    }
    out
}

/// One line on the rejected traffic of a run, by process and reason (most first), or `None`.
#[must_use]
pub fn rejected_line(drops: &BTreeMap<String, BTreeMap<String, u64>>) -> Option<String> {
    let mut all: Vec<(u64, String)> = drops
        .iter()
        .flat_map(|(p, c)| c.iter().map(move |(r, n)| (*n, format!("{p} {r}"))))
        .filter(|(n, _)| *n > 0)
        .collect();
    if all.is_empty() {
        return None;
    }
    all.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.cmp(&b.1)));
    let total: u64 = all.iter().map(|(n, _)| n).sum();
    let shown: Vec<String> = all.iter().take(8).map(|(n, what)| format!("{what} {n}")).collect();
    let more = if all.len() > 8 { format!(", and {} more kinds", all.len() - 8) } else { String::new() };
    Some(format!("rejected {total} inbound messages: {}{more}", shown.join(", ")))
}

/// The run's events, as they happen, and how many of them the run log has.
#[derive(Debug, Default)]
struct Events {
    list: Vec<Event>,
    logged: usize,
    conflicts: conflicts::Conflicts,
}

impl Events {
    fn push(&mut self, tick: u64, agent: AgentId, kind: &str, detail: impl Into<String>) {
        let detail = detail.into();
        info!(tick, agent, kind, %detail, "agent event");
        self.list.push(Event { tick, agent, kind: kind.to_owned(), detail });
    }

    /// Two different commands for agent `agent` and tick `tick`, seen at tick `k`.
    fn command_conflict(&mut self, drops: &SharedDrops, k: u64, agent: AgentId, tick: u64) {
        if let Some((agent, kind, detail)) = self.conflicts.command(drops, agent, tick) {
            self.push(k, agent, kind, detail);
        }
    }

    /// A frame of this run that the world did not publish, of tick `tick`, seen at tick `k`.
    fn forged_frame(&mut self, drops: &SharedDrops, k: u64, tick: u64) {
        if let Some((agent, kind, detail)) = self.conflicts.frame(drops, tick) {
            self.push(k, agent, kind, detail);
        }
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
    run: RunId,
    frame: zenoh::pubsub::Publisher<'static>,
    /// With near frames: each agent's publisher (`near/<id>`, by id) and the range.
    near: Option<NearFrames>,
    clock: zenoh::pubsub::Publisher<'static>,
    mode: ClockMode,
    ticks: u64,
    dt: f64,
    /// When the clock was last published: it goes out with the first frame, every twentieth
    /// of the run and the last frame, and otherwise at most every [`CLOCK_EVERY`] (nothing but
    /// progress and the run's mode depends on it; the end of a run is always announced).
    clock_sent: std::sync::Mutex<Option<Instant>>,
    published: conflicts::Published,
}

/// Each agent's own frame: the poses within its range (`near/<id>`).
struct NearFrames {
    range: f64,
    publishers: Vec<zenoh::pubsub::Publisher<'static>>,
}

impl NearFrames {
    /// Every agent's near frame of `f`, encoded, by id.
    fn encode(&self, run: RunId, f: &PoseFrame) -> Result<Vec<(AgentId, Vec<u8>)>, CodecError> {
        let near = stmr_proto::Neighbourhoods::new(f, self.range);
        f.poses.iter().map(|p| Ok((p.agent, encode(&FrameMsg { run, frame: near.frame_of(f, p.agent) })?))).collect()
    }

    /// Put each `(agent, bytes)` on that agent's key.
    async fn put(&self, frames: Vec<(AgentId, Vec<u8>)>) -> Result<(), RunError> {
        for (agent, bytes) in frames {
            if let Some(p) = self.publishers.get(agent as usize) {
                p.put(bytes).await.context("publishing a near frame")?;
            }
        }
        Ok(())
    }
}

/// How often the clock goes out with a frame: a progress bar's pace, not every tick's (which
/// cost every reader a message per tick).
const CLOCK_EVERY: Duration = Duration::from_millis(100);

impl Outputs {
    /// The clock (when due), then the frame, of `f.tick`.
    async fn publish(&self, f: &PoseFrame) -> Result<(), RunError> {
        let due = {
            let mut sent = self.clock_sent.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let now = Instant::now();
            // Every twentieth of the run too, so that progress (and `stmr bench`'s marks at
            // 20 % and 90 %) has its ticks however fast the run goes.
            let step = (self.ticks / 20).max(1);
            let due = f.tick >= self.ticks
                || f.tick.is_multiple_of(step)
                || sent.is_none_or(|t| now.saturating_duration_since(t) >= CLOCK_EVERY);
            if due {
                *sent = Some(now);
            }
            due
        };
        if due {
            let clock = ClockTick {
                run: self.run,
                tick: f.tick,
                stamp: f.stamp,
                dt: self.dt,
                mode: self.mode,
                ticks: Some(self.ticks),
                finished: false,
            };
            self.clock.put(encode(&clock)?).await.context("publishing the clock")?;
        }
        // The agents' frames first: theirs is the tick's critical path, the monitor's is not.
        if let Some(near) = &self.near {
            let frames = near.encode(self.run, f)?;
            for (_, bytes) in &frames {
                self.published.add(f.tick, bytes);
            }
            near.put(frames).await?;
        }
        let bytes = encode(&FrameMsg { run: self.run, frame: f.clone() })?;
        // Known before it goes out: the world hears its own frames too, and only its own.
        self.published.add(f.tick, &bytes);
        self.frame.put(bytes).await.context("publishing the frame")?;
        Ok(())
    }

    /// The frame of `f.tick` again, the same bytes (no clock): a lockstep tick whose commands
    /// from `missing` have not arrived (with near frames, theirs, and the whole frame for the
    /// agents that take it). An agent answers a repeated frame with the command it already sent.
    async fn resend(&self, f: &PoseFrame, missing: &[AgentId]) -> Result<(), RunError> {
        if let Some(near) = &self.near {
            let mut frames = near.encode(self.run, f)?;
            frames.retain(|(agent, _)| missing.binary_search(agent).is_ok());
            near.put(frames).await?;
        }
        let bytes = encode(&FrameMsg { run: self.run, frame: f.clone() })?;
        self.frame.put(bytes).await.context("publishing the frame again")?;
        Ok(())
    }

    /// The last clock message: the run is over (agents with `exit_when_done` leave).
    async fn finished(&self, tick: u64, stamp: f64) -> Result<(), RunError> {
        let clock = ClockTick {
            run: self.run,
            tick,
            stamp,
            dt: self.dt,
            mode: self.mode,
            ticks: Some(self.ticks),
            finished: true,
        };
        self.clock.put(encode(&clock)?).await.context("publishing the clock")?;
        Ok(())
    }
}

/// Everything a run loop works with.
struct Ctx<'a> {
    scenario: &'a Scenario,
    outputs: &'a Outputs,
    rx: &'a mut Receiver<Inbound>,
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

/// Drop reason of a command or report of tick `tick` that the world, at tick `k`, will not use:
/// ahead of any frame it published (forged), or behind.
fn unwanted(tick: u64, k: u64) -> &'static str {
    if tick > k { "implausible-tick" } else { "stale" }
}

/// A fresh run identity: this process's id, the time and a count of the runs this process has
/// started, mixed (SplitMix64's finaliser), never 0. Not a secret (anyone who hears a frame has it): it keeps runs apart, it does not
/// authenticate them; TLS and access control do that.
fn new_run_id() -> RunId {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    // Truncating the nanoseconds keeps their fast-moving low bits, which is what matters here.
    #[allow(clippy::cast_possible_truncation)]
    static STARTED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let nth = STARTED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut z = (nanos as u64) ^ (u64::from(std::process::id()) << 32) ^ nth.rotate_right(8);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)).max(1)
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
    let (tx, mut rx) = tokio::sync::mpsc::channel(inbound::capacity(scenario.agents));
    let drops = SharedDrops::default();
    let run = new_run_id();
    let published = conflicts::Published::default();
    let _inputs = declare(session, run, &published, &swarm, &scenario, fleet, &tx, &drops).await?;
    let block = CongestionControl::Block;
    let outputs = Outputs {
        run,
        frame: session
            .declare_publisher(swarm.writer_key(Role::World, Key::Frame)?)
            .congestion_control(block)
            .priority(CONTROL)
            .await
            .context("declaring the frame publisher")?,
        near: match scenario.sensing.near_frames() {
            Some(range) => {
                let mut publishers = Vec::with_capacity(scenario.agents as usize);
                for id in 0..scenario.agents {
                    publishers.push(
                        session
                            .declare_publisher(swarm.writer_key(Role::World, Key::Near(id))?)
                            .congestion_control(block)
                            .priority(CONTROL)
                            .await
                            .context("declaring the near-frame publishers")?,
                    );
                }
                Some(NearFrames { range, publishers })
            }
            None => None,
        },
        clock: session
            .declare_publisher(swarm.writer_key(Role::World, Key::Clock)?)
            .congestion_control(block)
            .priority(CONTROL)
            .await
            .context("declaring the clock publisher")?,
        mode,
        ticks: scenario.ticks(),
        dt: scenario.dt,
        clock_sent: std::sync::Mutex::new(None),
        published,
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
            let backend = relay::Relay::new(session, fleet, *watchdog, start_timeout, started, drops.clone()).await?;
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
    let missed = ending.latency.as_ref().map(|l| l.missed_ticks);
    // Agents lost within the last two seconds of an interrupted run went with the interrupt.
    let grace = (INTERRUPT_GRACE.as_secs_f64() / scenario.dt).ceil() as u64;
    let interrupted = ending.interrupted.then_some((ending.tick, grace));
    let mut problems = problems(scenario.agents, ending.tick, &events.list, missed, interrupted);
    problems.extend(events.conflicts.problems(&drops_by));
    if let Some(line) = rejected_line(&drops_by) {
        warn!("{line}");
    }
    let runtime = RuntimeSummary {
        mode,
        events: events.list,
        drops: drops_by,
        dropped_total,
        latency: ending.latency,
        problems: problems.clone(),
    };
    let summary = recorder.finish(&scenario, started.elapsed().as_secs_f64(), Some(runtime))?;
    info!(
        ticks = summary.ticks,
        wall = summary.wall_seconds,
        drops = dropped_total,
        healthy = summary.healthy,
        "world finished"
    );
    if let Some(e) = ending.error {
        return Err(e);
    }
    if ending.interrupted {
        return Err(RunError::Interrupted { tick: ending.tick, relay: fleet.is_some() });
    }
    if !problems.is_empty() {
        return Err(RunError::Degraded { problems });
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(tick: u64, agent: AgentId, kind: &str) -> Event {
        Event { tick, agent, kind: kind.into(), detail: String::new() }
    }

    #[test]
    fn a_clean_run_has_no_problems() {
        let joined: Vec<Event> = (0..5).map(|a| e(0, a, "joined")).collect();
        assert!(problems(5, 300, &joined, Some(0), None).is_empty());
        assert!(problems(5, 300, &joined, None, None).is_empty());
        // 1 % exactly is still healthy: 5 agents × 301 ticks, 15 missed.
        assert!(problems(5, 300, &joined, Some(15), None).is_empty());
    }

    #[test]
    fn lost_for_good_too_many_missed_and_interrupted_are_problems() {
        let mut ev: Vec<Event> = (0..5).map(|a| e(0, a, "joined")).collect();
        ev.push(e(100, 2, "lost"));
        assert_eq!(
            problems(5, 300, &ev, None, None),
            ["agent 2 lost at tick 100 and never back", "201 of 1505 agent-ticks missed (13.4 %, more than 1 %)"]
        );
        // Back again after 10 ticks: 10 of 1505 missed in lockstep, healthy.
        ev.push(e(110, 2, "rejoined"));
        assert!(problems(5, 300, &ev, None, None).is_empty());
        // In real time the loop's own count decides.
        assert_eq!(problems(5, 300, &ev, Some(16), None), ["16 of 1505 agent-ticks missed (1.1 %, more than 1 %)"]);
        assert_eq!(problems(5, 300, &ev, Some(0), Some((42, 40))), ["interrupted at tick 42"]);
        // Agents lost by the same Ctrl-C as the world are not blamed; one lost long before is.
        let mut ctrl_c: Vec<Event> = (0..5).map(|a| e(0, a, "joined")).collect();
        ctrl_c.push(e(150, 3, "lost"));
        ctrl_c.push(e(154, 4, "lost"));
        assert_eq!(problems(5, 155, &ctrl_c, Some(0), Some((155, 40))), ["interrupted at tick 155"]);
        ctrl_c.push(e(20, 1, "lost"));
        assert_eq!(
            problems(5, 155, &ctrl_c, Some(0), Some((155, 40))),
            ["interrupted at tick 155", "agent 1 lost at tick 20 and never back"]
        );
        // A short run of one robot: one or two late commands are not a degraded run, three are.
        let one: Vec<Event> = vec![e(0, 0, "joined")];
        assert!(problems(1, 60, &one, Some(2), None).is_empty());
        assert_eq!(problems(1, 60, &one, Some(3), None), ["3 of 61 agent-ticks missed (4.9 %, more than 1 %)"]);
    }

    #[test]
    fn rejected_traffic_is_one_line_most_first() {
        let mut d = BTreeMap::new();
        assert_eq!(rejected_line(&d), None);
        d.insert("world".to_owned(), BTreeMap::from([("cmd/stale".to_owned(), 2), ("cmd/decode".to_owned(), 0)]));
        d.insert("agent/1".to_owned(), BTreeMap::from([("frame/implausible-tick".to_owned(), 5)]));
        assert_eq!(
            rejected_line(&d).unwrap(),
            "rejected 7 inbound messages: agent/1 frame/implausible-tick 5, world cmd/stale 2"
        );
    }
}
