//! The agent process's loop (feature `runtime`): one [`Agent`] on a Zenoh session. It subscribes
//! to raw pose frames only (the whole frame, or its near frame), decides on each with
//! [`Agent::decide`] (the code `stmr sim` runs), and publishes its command with its attention
//! report, one message per frame. When `shutdown` resolves (or, with
//! [`Options::exit_when_done`], when the world announces the end of its run) it publishes a stop
//! command and leaves.
//!
//! The caller owns the session and the shutdown future, so a test can run many agents in one
//! process, each with its own session, and stop them at will.

use std::future::Future;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use stmr_config::Scenario;
use stmr_net::{NetError, ZenohContext, fetch_scenario, payload, serve_drops};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{Key, KeyError, Role, Swarm};
use stmr_proto::ticks::{TickGate, Verdict};
use stmr_proto::{AgentId, ClockTick, CmdMsg, CodecError, FrameMsg, RunId, decode, encode};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::{Agent, AgentError};

/// Where the agent's scenario comes from.
#[derive(Debug, Clone)]
pub enum ScenarioSource {
    /// Given (read from a file by the caller).
    Given(Box<Scenario>),
    /// Fetched from the world's `world/scenario` queryable, waiting at most this long.
    FromWorld(Duration),
}

/// What the agent loop needs besides its session.
#[derive(Debug, Clone)]
pub struct Options {
    pub id: AgentId,
    pub swarm: Swarm,
    pub scenario: ScenarioSource,
    /// Leave when the world's clock says its run is finished (agents that a service manager
    /// restarts for the next run, as on real robots).
    pub exit_when_done: bool,
    /// Take the whole frame even when the world sends near frames: the same decisions, and on a
    /// host running many agents its router then carries one frame a tick for all of them instead
    /// of each one's neighbourhood (docs/hosts.md).
    pub whole_frame: bool,
}

/// Why the agent loop stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Key(#[from] KeyError),
    #[error("agent id {id} is outside the scenario's 0..{agents}")]
    BadId { id: AgentId, agents: u32 },
    #[error(
        "agent {id} is already running in swarm {swarm} (its liveliness token is present): give this one another --id"
    )]
    DuplicateId { id: AgentId, swarm: String },
    #[error("encoding the stop command: {0}")]
    Encode(#[from] CodecError),
}

/// How the agent loop ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ended {
    /// `shutdown` resolved before the scenario was known.
    BeforeStart,
    /// `shutdown` resolved.
    Shutdown,
    /// The world finished its run (with [`Options::exit_when_done`]).
    WorldFinished,
}

/// How many consecutive frames elsewhere make the agent follow its world there (a restarted
/// world); how far ahead a frame may be is [`stmr_proto::ticks::FRAME_WINDOW_S`].
const FRAME_CONFIRM: u32 = 3;

/// How many different frames for one tick an agent decides on: the real one and a few forged ones;
/// a flood of them costs one comparison each.
const COPIES_DECIDED: u32 = 4;

/// The least time between two copies of one command sent for a repeated frame.
const RESEND_GAP: Duration = Duration::from_millis(50);

/// How many of its last answers an agent can send again: a forged frame k + 1 taken before the
/// world asks again for tick k leaves the answer to k one back.
const ANSWERS_KEPT: usize = 4;

/// A frame decided on (its bytes), and the command sent for it.
struct Answer {
    tick: u64,
    frame: Vec<u8>,
    command: Vec<u8>,
    sent_at: Instant,
}

/// The agent's state and its outputs, driven from the frame callback.
struct Core {
    agent: Agent,
    /// The state before the last decision: a different frame for the same tick (one of them
    /// forged) is decided on again from it, so a forged frame that came first costs no tick of
    /// the real one.
    before: Option<Agent>,
    copies: u32,
    /// The last frames decided on (their bytes) and the commands sent for them.
    answers: std::collections::VecDeque<Answer>,
    scenario: Scenario,
    /// Frames are taken only from the run followed, as their ticks move forward plausibly.
    ticks: TickGate,
    last_tick: Option<u64>,
    /// The run of the last frame taken (0 before the first).
    run: RunId,
    cmd_pub: zenoh::pubsub::Publisher<'static>,
}

impl Core {
    /// Decide on one frame and publish the command with its attention report, in one message.
    /// Errors are (drop reason, message).
    fn decide(&mut self, msg: &FrameMsg, bytes: &[u8], drops: &SharedDrops) -> Result<(), (&'static str, String)> {
        let frame = &msg.frame;
        // A frame already answered (whichever of a tick's copies was decided on last).
        if msg.run == self.run && self.answers.iter().any(|a| a.tick == frame.tick && a.frame == bytes) {
            return self.answer_again(frame.tick, bytes);
        }
        if msg.run == self.run && self.last_tick == Some(frame.tick) {
            let detail = format!("two different frames for tick {} of run {:x}: possible forgery", frame.tick, msg.run);
            if drops.count("frame", "conflict") {
                warn!(agent = self.agent.id(), "{detail} (further ones counted, logged at most every 5 s)");
            }
            self.copies += 1;
            let Some(before) = self.before.clone().filter(|_| self.copies <= COPIES_DECIDED) else {
                return Ok(());
            };
            // A copy that cannot be decided on (no pose for this agent) leaves the state as it was.
            let current = std::mem::replace(&mut self.agent, before);
            return self.publish(msg, bytes).inspect_err(|_| self.agent = current);
        }
        let verdict = self.ticks.check_run(msg.run, frame.tick);
        match verdict {
            Verdict::Next => {}
            Verdict::Resynced { backwards, new_run } => {
                info!(
                    agent = self.agent.id(),
                    tick = frame.tick,
                    run = msg.run,
                    backwards,
                    new_run,
                    "following the world to a new tick"
                );
                if backwards || new_run {
                    // A new run (a restarted world): start afresh.
                    self.agent = Agent::new(self.agent.id(), &self.scenario);
                }
            }
            Verdict::OtherRun => {
                return Err((verdict.reason(), format!("frame of run {:x}, following run {:x}", msg.run, self.run)));
            }
            Verdict::Stale | Verdict::Implausible => {
                return Err((
                    verdict.reason(),
                    format!("frame of tick {} after tick {:?}", frame.tick, self.last_tick),
                ));
            }
        }
        self.copies = 1;
        self.publish(msg, bytes)
    }

    /// A frame already answered, again: the world asking for a command that did not arrive. The
    /// same command again, at most once per [`RESEND_GAP`] (a replayed frame costs no more).
    fn answer_again(&mut self, tick: u64, bytes: &[u8]) -> Result<(), (&'static str, String)> {
        let stale = || ("stale", format!("frame of tick {tick} again"));
        let answer = self.answers.iter_mut().find(|a| a.tick == tick && a.frame == bytes).ok_or_else(stale)?;
        if answer.sent_at.elapsed() < RESEND_GAP {
            return Err(stale());
        }
        answer.sent_at = Instant::now();
        self.cmd_pub.put(answer.command.clone()).wait().map_err(|e| ("publish", e.to_string()))
    }

    /// Decide on `msg` (taken) from the current state, and publish the command.
    fn publish(&mut self, msg: &FrameMsg, bytes: &[u8]) -> Result<(), (&'static str, String)> {
        let frame = &msg.frame;
        let before = self.agent.clone();
        let decision = self.agent.decide(frame).map_err(|e| {
            let why = match e {
                AgentError::MissingSelf { .. } => "missing-self",
                AgentError::Stale { .. } => "stale",
            };
            (why, e.to_string())
        })?;
        self.before = Some(before);
        self.last_tick = Some(frame.tick);
        self.run = msg.run;
        let out = CmdMsg { run: msg.run, command: decision.command, attention: Some(decision.attention) };
        let out_bytes = encode(&out).map_err(|e| ("encode", e.to_string()))?;
        if self.answers.len() == ANSWERS_KEPT {
            self.answers.pop_front();
        }
        let answer = Answer { tick: frame.tick, frame: bytes.to_vec(), command: out_bytes, sent_at: Instant::now() };
        let put = self.cmd_pub.put(answer.command.clone()).wait().map_err(|e| ("publish", e.to_string()));
        self.answers.push_back(answer);
        put
    }
}

/// Run agent `options.id` on `session` until `shutdown` resolves (or the world finishes, with
/// [`Options::exit_when_done`]). The session stays open: the caller closes it.
pub async fn run(
    session: &zenoh::Session,
    options: Options,
    shutdown: impl Future<Output = ()>,
) -> Result<Ended, RunError> {
    let Options { id, swarm, scenario, exit_when_done, whole_frame } = options;
    tokio::pin!(shutdown);
    let scenario = match scenario {
        ScenarioSource::Given(s) => *s,
        ScenarioSource::FromWorld(timeout) => tokio::select! {
            s = fetch_scenario(session, &swarm, timeout) => s?,
            () = &mut shutdown => return Ok(Ended::BeforeStart),
        },
    };
    if id >= scenario.agents {
        return Err(RunError::BadId { id, agents: scenario.agents });
    }
    // Two agents with one id would both steer one robot: the second one refuses to start.
    let alive = swarm.writer_key(Role::Agent, Key::AliveAgent(id))?;
    let replies = session
        .liveliness()
        .get(&alive)
        .timeout(Duration::from_millis(500))
        .await
        .context("asking for agent tokens")?;
    while let Ok(reply) = replies.recv_async().await {
        if reply.result().is_ok() {
            return Err(RunError::DuplicateId { id, swarm: swarm.to_string() });
        }
    }
    let agent = Agent::new(id, &scenario);
    let window = stmr_proto::ticks::frame_window(scenario.dt);
    let block = CongestionControl::Block;
    let cmd_pub = session
        .declare_publisher(swarm.writer_key(Role::Agent, Key::Cmd(id))?)
        .congestion_control(block)
        // The control loop's own queue on every link, as the world's frames (a flood at the
        // default priority cannot hold it up).
        .priority(zenoh::qos::Priority::InteractiveHigh)
        .await
        .context("declaring the command publisher")?;
    // Each frame is decided on in Zenoh's own callback: decode, decide, publish, with no hop to
    // another thread. Garbage is counted and dropped there and can never delay a real frame. The
    // lock is only ever contended by the final stop command.
    let drops = SharedDrops::default();
    let core = Arc::new(Mutex::new(Core {
        agent,
        before: None,
        copies: 0,
        answers: std::collections::VecDeque::with_capacity(ANSWERS_KEPT),
        scenario: scenario.clone(),
        ticks: TickGate::new(window, FRAME_CONFIRM),
        last_tick: None,
        run: 0,
        cmd_pub,
    }));
    let (d, c) = (drops.clone(), core.clone());
    let max_frame = stmr_proto::max_frame_len(scenario.agents);
    // Its own neighbourhood when the world sends near frames (the same poses the range keeps of
    // the whole frame), else the whole frame: one message per tick either way.
    let frame_key = if scenario.sensing.near_frames().is_some() && !whole_frame { Key::Near(id) } else { Key::Frame };
    let subscriber = session
        .declare_subscriber(swarm.reader_key(Role::Agent, frame_key)?)
        .callback(move |s| {
            // Longer than any frame of this run can be: not even decoded.
            if s.payload().len() > max_frame {
                if d.count("frame", "too-large") {
                    warn!(agent = id, bytes = s.payload().len(), max_frame, "dropped a frame too large for this run (further drops counted, logged at most every 5 s)");
                }
                return;
            }
            let bytes = payload(&s);
            let frame = match decode::<FrameMsg>(&bytes) {
                Ok(f) => f,
                Err(e) => {
                    if d.count("frame", e.label()) {
                        warn!(agent = id, error = %e, "dropped a frame (further drops counted, logged at most every 5 s)");
                    }
                    return;
                }
            };
            let mut core = c.lock().unwrap_or_else(PoisonError::into_inner);
            if let Err((why, e)) = core.decide(&frame, &bytes, &d)
                && d.count("frame", why)
            {
                warn!(agent = id, error = %e, "ignored a frame (further cases counted, logged at most every 5 s)");
            }
        })
        .await
        .context("subscribing to frames")?;
    // Its drop counters, for the world's summary and the monitor.
    let drops_q = serve_drops(session, &swarm, Role::Agent, Key::AgentDrops(id), drops.clone())
        .await
        .context("declaring the drops queryable")?;
    // Presence is announced only once the agent can hear frames: the world starts (or waits for
    // it) as soon as the token appears, and the declarations reach the router in this order.
    let token = session
        .liveliness()
        .declare_token(swarm.writer_key(Role::Agent, Key::AliveAgent(id))?)
        .await
        .context("declaring liveliness")?;
    // The world's last clock message: with exit_when_done it ends the agent too; without, the
    // agent says once per run that it stays for the next one (it is not stuck).
    let done = Arc::new(tokio::sync::Notify::new());
    let said = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let _clock = {
        let (n, c, d, said) = (done.clone(), core.clone(), drops.clone(), said.clone());
        session
            .declare_subscriber(swarm.reader_key(Role::Agent, Key::Clock)?)
            .callback(move |s| {
                let Ok(clock) = decode::<ClockTick>(&payload(&s)) else { return };
                if !clock.finished {
                    return;
                }
                // Only the end of the run and tick this agent is at ends it, not a forged one
                // of another tick or a stray world's.
                let (last, run) = {
                    let core = c.lock().unwrap_or_else(PoisonError::into_inner);
                    (core.last_tick, core.run)
                };
                if clock.run == run && last.is_some_and(|l| clock.tick == l || Some(clock.tick) == l.checked_add(1)) {
                    if exit_when_done {
                        n.notify_one();
                    } else if said.swap(run, std::sync::atomic::Ordering::Relaxed) != run {
                        info!(
                            agent = id,
                            tick = clock.tick,
                            "the world finished its run; staying for the next one (Ctrl-C stops this agent; \
                             --exit-when-done makes it leave with the run)"
                        );
                    }
                } else if d.count("clock", if clock.run == run { "implausible-tick" } else { "other-run" }) {
                    warn!(
                        agent = id,
                        tick = clock.tick,
                        run = clock.run,
                        "ignored an end of run for another tick or run"
                    );
                }
            })
            .await
            .context("subscribing to the clock")?
    };
    let frames = if frame_key == Key::Frame { "whole" } else { "near" };
    info!(agent = id, scenario = %scenario.name, frames, "agent ready");
    let ended = tokio::select! {
        () = &mut shutdown => Ended::Shutdown,
        () = done.notified() => {
            info!(agent = id, "the world finished its run");
            Ended::WorldFinished
        }
    };
    drop(subscriber);
    drop(drops_q);
    {
        // A parting stop, in the run it decided in (none if it never decided: nothing to stop).
        let core = core.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(last) = core.last_tick {
            let stop = CmdMsg::stop(core.run, id, last.saturating_add(1));
            if let Err(e) = core.cmd_pub.put(encode(&stop)?).wait() {
                warn!(agent = id, error = %e, "could not publish the stop command");
            }
        }
    }
    info!(agent = id, drops = drops.snapshot().total(), "agent leaving");
    drop(token);
    Ok(ended)
}
