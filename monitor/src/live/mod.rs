//! The live monitor (feature `runtime`): subscribes to the swarm's pose frames and attention
//! reports, computes the metrics of every complete tick with `stmr-metrics`' `Tracker`, serves
//! the current snapshot on `monitor/report`, and shows it once per second — as a terminal
//! dashboard, as plain lines, as JSON lines, or not at all ([`Display::Quiet`], for tests that
//! run a monitor inside their own process).
//!
//! A tick is complete when the next tick's frame (or the world's `finished` clock) arrives: the
//! world only moves on once it has every live agent's report, so by then they have all been
//! delivered.

pub mod dashboard;
pub mod view;

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use stmr_metrics::{MetricsRow, Tracker};
use stmr_net::{NetError, ZenohContext, collect_drops, dropped, fetch_scenario, payload, serve_drops};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{self, Key, KeyError, Role, Swarm};
use stmr_proto::ticks::{TickGate, Verdict};
use stmr_proto::{AgentId, AttentionReport, ClockTick, CmdMsg, FrameMsg, PoseFrame, RunId, decode};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::handlers::RingChannel;
use zenoh::sample::SampleKind;

use view::View;

/// Where the live view goes, once per second.
#[derive(Debug)]
pub enum Display {
    /// The terminal dashboard, with the log lines it shows.
    Dashboard(dashboard::LogBuffer),
    /// One plain line per second on stdout (skipped while nothing changes).
    Plain,
    /// One JSON snapshot per second on stdout (skipped while nothing changes).
    Json,
    /// Nothing: the caller reads the result.
    Quiet,
}

/// What the live monitor needs besides its session.
pub struct Options {
    pub swarm: Swarm,
    /// How long to wait for the world's scenario.
    pub scenario_timeout: Duration,
    /// Stop after the first complete tick.
    pub once: bool,
    /// Stop when the world announces the end of the run.
    pub exit_when_done: bool,
    pub display: Display,
    /// What becomes of each complete tick's metrics row.
    pub rows: Rows,
    /// Also called with each complete tick (its frame, reports, row and switch count), e.g. to
    /// stream it to Foxglove.
    pub on_tick: Option<OnTick>,
}

impl std::fmt::Debug for Options {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Options")
            .field("swarm", &self.swarm)
            .field("scenario_timeout", &self.scenario_timeout)
            .field("once", &self.once)
            .field("exit_when_done", &self.exit_when_done)
            .field("display", &self.display)
            .field("rows", &self.rows)
            .field("on_tick", &self.on_tick.is_some())
            .finish()
    }
}

/// A hook on each complete tick: frame, attention reports, metrics row, switches, and the view
/// after the tick.
pub type OnTick = Box<dyn FnMut(&PoseFrame, &[AttentionReport], &MetricsRow, u64, &View) + Send>;

/// Where the metrics rows of a live run go.
pub enum Rows {
    /// Kept in memory, for [`Outcome::rows`] (a test, a short run).
    Keep,
    /// Handed to this sink as each tick completes and not kept: memory stays flat however long
    /// the run (`stmr-monitor --out` writes its CSV so).
    Stream(Box<dyn FnMut(&MetricsRow) + Send>),
}

impl std::fmt::Debug for Rows {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Keep => "Rows::Keep",
            Self::Stream(_) => "Rows::Stream",
        })
    }
}

/// Why the live monitor stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Key(#[from] KeyError),
    #[error(transparent)]
    Dashboard(#[from] dashboard::DashboardError),
}

/// What the live monitor saw.
#[derive(Debug)]
pub struct Outcome {
    /// The last view (swarm, live agents, latest metrics, drops by process).
    pub view: View,
    /// The metrics of every complete tick, in order ([`Rows::Keep`]; empty with
    /// [`Rows::Stream`]).
    pub rows: Vec<MetricsRow>,
}

/// A decoded sample.
#[derive(Debug)]
enum Item {
    Frame(RunId, PoseFrame),
    /// The attention report of an agent's command (parting stops carry none).
    Attention(RunId, AttentionReport),
    Clock(ClockTick),
}

/// Decode a sample of the swarm by its key; garbage is counted here, on Zenoh's thread, so it
/// never occupies the queue in front of real data.
fn decode_item(s: &zenoh::sample::Sample, agents: u32, drops: &SharedDrops) -> Option<Item> {
    let what = |what: &str, e: &dyn std::fmt::Display, why: &str| {
        if drops.count(what, why) {
            warn!(what, why, error = %e, "dropped a sample (further drops counted, logged at most every 5 s)");
        }
    };
    let key = keys::parse(s.key_expr().as_str());
    // Longer than any frame or command of this run can be: not even decoded.
    let len = s.payload().len();
    match key {
        Ok((_, Key::Frame)) if len > stmr_proto::max_frame_len(agents) => {
            what("frame", &len, "too-large");
            return None;
        }
        Ok((_, Key::Cmd(_))) if len > stmr_proto::max_cmd_len(agents) => {
            what("cmd", &len, "too-large");
            return None;
        }
        _ => {}
    }
    let bytes = payload(s);
    match key {
        Ok((_, Key::Frame)) => match decode::<FrameMsg>(&bytes) {
            Ok(m) => Some(Item::Frame(m.run, m.frame)),
            Err(e) => {
                what("frame", &e, e.label());
                None
            }
        },
        Ok((_, Key::Cmd(id))) => match decode::<CmdMsg>(&bytes) {
            Ok(m) if m.command.agent == id => m.attention.map(|a| Item::Attention(m.run, a)),
            Ok(m) => {
                what("cmd", &m.command.agent, "id-mismatch");
                None
            }
            Err(e) => {
                what("cmd", &e, e.label());
                None
            }
        },
        Ok((_, Key::Clock)) => match decode::<ClockTick>(&bytes) {
            Ok(c) => Some(Item::Clock(c)),
            Err(e) => {
                what("clock", &e, e.label());
                None
            }
        },
        Ok(_) => None,
        Err(e) => {
            what("key", &e, "unknown");
            None
        }
    }
}

#[derive(Debug, Default)]
struct Pending {
    frame: Option<PoseFrame>,
    /// Other frames heard for this tick (forged ones), each counted once as a conflict.
    others: Vec<PoseFrame>,
    /// The first report of each agent for this tick.
    reports: BTreeMap<AgentId, AttentionReport>,
}

/// Where the live view goes. Plain and JSON output skip a line equal to the one before (a
/// finished or stalled run does not repeat itself every second).
enum Output {
    Plain(String),
    Json(String),
    Dashboard(dashboard::Dashboard),
    Quiet,
}

impl Output {
    /// Show the view (once per second).
    fn show(&mut self, view: &View) -> Result<(), dashboard::DashboardError> {
        let (last, line) = match self {
            Self::Plain(last) => (last, view.line()),
            Self::Json(last) => (last, Some(view.json().to_string())),
            Self::Dashboard(d) => return d.draw(view),
            Self::Quiet => return Ok(()),
        };
        if let Some(line) = line
            && line != *last
        {
            println!("{line}");
            *last = line;
        }
        Ok(())
    }
}

/// Run the live monitor on `session` until `shutdown` resolves (or the run ends, or the first
/// complete tick with [`Options::once`]). `None` when `shutdown` came before the scenario did.
/// The session stays open: the caller closes it.
#[allow(clippy::too_many_lines)]
pub async fn run(
    session: &zenoh::Session,
    options: Options,
    shutdown: impl Future<Output = ()>,
) -> Result<Option<Outcome>, LiveError> {
    let Options { swarm, scenario_timeout, once, exit_when_done, display, rows: mut sink, mut on_tick } = options;
    let swarm = &swarm;
    tokio::pin!(shutdown);
    let scenario = tokio::select! {
        s = fetch_scenario(session, swarm, scenario_timeout) => s?,
        () = &mut shutdown => return Ok(None),
    };
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let mut tracker = Tracker::new(&ids, scenario.monitor.weights);
    let drops = SharedDrops::default();
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Item>(65_536);
    let d = drops.clone();
    // Frames, the attention reports of the agents' commands, and the clock.
    let mut subscriptions = Vec::new();
    let agents = scenario.agents;
    for key in [Key::Frame, Key::Cmd(0), Key::Clock] {
        let key = swarm.reader_key(Role::Monitor, key)?;
        let (d, tx) = (d.clone(), tx.clone());
        subscriptions.push(
            session
                .declare_subscriber(key)
                .callback(move |s| {
                    if let Some(item) = decode_item(&s, agents, &d)
                        && tx.try_send(item).is_err()
                        && d.count("queue", "full")
                    {
                        warn!("monitor queue full: dropping samples");
                    }
                })
                .await
                .context("declaring the monitor's subscriptions")?,
        );
    }
    drop(tx);
    let alive = session
        .liveliness()
        .declare_subscriber(swarm.reader_key(Role::Monitor, Key::AliveAgent(0))?)
        .history(true)
        .with(RingChannel::new(1024))
        .await
        .context("declaring the monitor's subscriptions")?;
    let mut view = View::new(swarm.as_str(), &scenario);
    // The current snapshot, served to any Zenoh client on `monitor/report`.
    let current = Arc::new(Mutex::new(view.json().to_string()));
    let served = current.clone();
    let _queryable = session
        .declare_queryable(swarm.writer_key(Role::Monitor, Key::Report)?)
        .callback(move |q| {
            let text = served.lock().unwrap_or_else(PoisonError::into_inner).clone();
            if let Err(e) =
                q.reply(q.key_expr().clone(), text).encoding(zenoh::bytes::Encoding::APPLICATION_JSON).wait()
            {
                warn!(error = %e, "could not answer a report query");
            }
        })
        .await
        .context("declaring the monitor's subscriptions")?;
    let _drops_q = serve_drops(session, swarm, Role::Monitor, Key::MonitorDrops, drops.clone())
        .await
        .context("declaring the monitor's subscriptions")?;
    let _token = session
        .liveliness()
        .declare_token(swarm.writer_key(Role::Monitor, Key::AliveMonitor)?)
        .await
        .context("declaring the monitor's subscriptions")?;
    info!(swarm = %swarm, agents = scenario.agents, "monitor ready");
    // Every other process's drop counters, asked for once per second (counters only grow).
    let others = Arc::new(Mutex::new(view::DropTable::new()));
    let poll = {
        let (session, swarm, others, bad) = (session.clone(), swarm.clone(), others.clone(), drops.clone());
        let agents = scenario.agents;
        tokio::spawn(async move {
            loop {
                let table = collect_drops(&session, &swarm, agents, Duration::from_millis(500), &bad).await;
                // Each process's latest answer: one that has gone (the world, which may host the
                // router, ends first) keeps its last counts.
                others.lock().unwrap_or_else(PoisonError::into_inner).extend(table);
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        })
    };
    let update_drops = |view: &mut View| {
        let mut table = others.lock().unwrap_or_else(PoisonError::into_inner).clone();
        table.insert("monitor".to_owned(), drops.snapshot().by_reason());
        view.drops = table;
    };

    let (quit_tx, mut quit_rx) = tokio::sync::mpsc::unbounded_channel();
    let mut output = match display {
        Display::Dashboard(logs) => Output::Dashboard(dashboard::Dashboard::start(logs, quit_tx)?),
        Display::Json => Output::Json(String::new()),
        Display::Plain => Output::Plain(String::new()),
        Display::Quiet => Output::Quiet,
    };
    let mut refresh = tokio::time::interval(Duration::from_secs(1));
    refresh.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    refresh.tick().await;
    if let Output::Dashboard(d) = &mut output {
        d.draw(&view)?;
    }

    // (t, switches) of the ticks of the last simulated second.
    let mut recent: std::collections::VecDeque<(f64, u64)> = std::collections::VecDeque::new();
    let mut pending: BTreeMap<u64, Pending> = BTreeMap::new();
    let mut first_frame: Option<u64> = None;
    // Frames are taken only as their ticks move forward plausibly, reports only for ticks near
    // the frames': no forged tick can hold up the view, and what waits is bounded by the run.
    let window = stmr_proto::ticks::frame_window(scenario.dt);
    let mut frames = TickGate::new(window, 3);
    let max_pending = usize::try_from(2 * window + 4).unwrap_or(usize::MAX);
    let mut rows: Vec<MetricsRow> = Vec::new();
    let mut last_tick: Option<u64> = None;
    let mut live = std::collections::BTreeSet::new();
    let mut done = false;
    while !done {
        tokio::select! {
            () = &mut shutdown => break,
            _ = quit_rx.recv() => break,
            _ = refresh.tick(), if !once => {
                update_drops(&mut view);
                *current.lock().unwrap_or_else(PoisonError::into_inner) = view.json().to_string();
                output.show(&view)?;
            }
            s = alive.recv_async() => {
                let Ok(s) = s else { break };
                if let Ok((_, Key::AliveAgent(a))) = keys::parse(s.key_expr().as_str()) {
                    if s.kind() == SampleKind::Put { live.insert(a); } else { live.remove(&a); }
                }
                view.live = live.len();
            }
            item = rx.recv() => {
                let Some(item) = item else { break };
                let mut complete_before = None;
                match item {
                    Item::Frame(run, f) => {
                        let verdict = frames.check_run(run, f.tick);
                        if !verdict.taken() {
                            // A different frame for a tick still pending: one of the two is forged
                            // (the first one heard is kept).
                            let ours = frames.run() == Some(run);
                            // The same frame again (the world asking for a command that did not
                            // arrive) is no new conflict.
                            let why = match pending.get_mut(&f.tick).filter(|p| ours && p.frame.is_some()) {
                                Some(p) if p.frame.as_ref() == Some(&f) || p.others.contains(&f) => "again",
                                Some(p) => {
                                    if p.others.len() < 8 {
                                        p.others.push(f.clone());
                                    }
                                    "conflict"
                                }
                                None => verdict.reason(),
                            };
                            dropped(&drops, "frame", why, &format!("run {run:x} tick {} after {:?}", f.tick, frames.last()));
                            continue;
                        }
                        if let Verdict::Resynced { new_run: true, .. } = verdict {
                            // Reports waiting were of the run left behind.
                            pending.clear();
                        }
                        let tick = f.tick;
                        // Reports of ticks before the first frame heard are from before this
                        // monitor's frame subscription reached the world: not drops, just
                        // before its time (a monitor joining, or the world's first publications
                        // racing the subscription's propagation).
                        if first_frame.is_none() {
                            first_frame = Some(tick);
                            view.since_tick = Some(tick);
                            if tick > 0 {
                                info!(tick, "joined the run at tick {tick}: the union graph, attentional work and switch counts start there");
                            }
                            pending.retain(|&t, _| t >= tick);
                        }
                        // Tick k is complete at frame k + 2 (or the end of the run). Frame k + 1
                        // is too early: the world hosts the router, hears an agent's command of
                        // tick k and may publish frame k + 1 before the router has passed the
                        // same command (its attention report) on to this monitor. Frame k + 2
                        // needs every agent to have answered k + 1 first.
                        complete_before = Some(tick.saturating_sub(1));
                        pending.entry(tick).or_default().frame = Some(f);
                    }
                    Item::Attention(run, a) => {
                        let near = frames.last().is_none_or(|l| a.tick.saturating_add(window) >= l && a.tick <= l + window);
                        if a.agent >= scenario.agents {
                            dropped(&drops, "cmd", "unknown-agent", &format!("agent {}", a.agent));
                        } else if frames.run().is_some_and(|r| r != run) {
                            dropped(&drops, "cmd", "other-run", &format!("agent {} run {run:x}", a.agent));
                        } else if let Err(why) = a.check(scenario.agents) {
                            dropped(&drops, "cmd", why, &format!("agent {}", a.agent));
                        } else if !near {
                            let ahead = frames.last().is_some_and(|l| a.tick > l);
                            dropped(&drops, "cmd", if ahead { "implausible-tick" } else { "stale" }, &format!("tick {}", a.tick));
                        } else {
                            pending.entry(a.tick).or_default().reports.entry(a.agent).or_insert(a);
                            while pending.len() > max_pending {
                                pending.pop_first();
                                dropped(&drops, "cmd", "overflow", &"too many ticks waiting");
                            }
                        }
                    }
                    // Only the end of the run followed, at the tick of its latest frame, ends
                    // the view, not a forged one or a stray world's.
                    Item::Clock(c) if frames.run().is_some_and(|r| r != c.run) => {
                        dropped(&drops, "clock", "other-run", &format!("clock of run {:x}", c.run));
                    }
                    Item::Clock(c) if c.finished && frames.last().is_some_and(|l| c.tick < l || c.tick > l + 1) => {
                        dropped(&drops, "clock", "implausible-tick", &format!("end of run at tick {}", c.tick));
                    }
                    Item::Clock(c) => {
                        view.mode = Some(c.mode);
                        view.ticks = c.ticks;
                        if c.finished {
                            view.finished = true;
                            complete_before = Some(c.tick.saturating_add(1));
                            done = exit_when_done;
                        }
                    }
                }
                let Some(limit) = complete_before else { continue };
                while let Some(entry) = pending.first_entry() {
                    if *entry.key() >= limit { break; }
                    let (tick, p) = entry.remove_entry();
                    let Some(f) = p.frame else {
                        drops.count("tick", "no-frame");
                        continue;
                    };
                    if last_tick.is_some_and(|t| t >= tick) {
                        continue;
                    }
                    last_tick = Some(tick);
                    // Tracker nodes are the scenario's ids; reports in id order.
                    let reports: Vec<AttentionReport> = p.reports.into_values().collect();
                    let row = tracker.observe(tick, f.stamp, &f.poses, &reports);
                    let switched = reports.iter().filter(|r| r.stmd.is_some_and(|s| s.switched)).count() as u64;
                    recent.push_back((row.t, switched));
                    while recent.front().is_some_and(|&(t, _)| t <= row.t - 1.0) {
                        recent.pop_front();
                    }
                    view.switches_per_second = recent.iter().map(|&(_, n)| n).sum::<u64>() as f64;
                    view.row = Some(row);
                    view.history.push(&row);
                    update_drops(&mut view);
                    if let Some(hook) = on_tick.as_mut() {
                        hook(&f, &reports, &row, switched, &view);
                    }
                    *current.lock().unwrap_or_else(PoisonError::into_inner) = view.json().to_string();
                    match &mut sink {
                        Rows::Keep => rows.push(row),
                        Rows::Stream(f) => f(&row),
                    }
                    if once {
                        done = true;
                    }
                }
            }
        }
    }
    poll.abort();
    update_drops(&mut view);
    drop(output); // restores the terminal before the caller's last words
    Ok(Some(Outcome { view, rows }))
}
