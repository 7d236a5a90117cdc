//! `stmr-monitor` (live): subscribes to the swarm's pose frames and attention reports, computes
//! the monitor library's metrics for every complete tick, and shows them once per second — as a
//! terminal dashboard when standard output is a terminal, as plain lines (or JSON) otherwise —
//! and writes `metrics.csv` on exit.
//!
//! A tick is complete when the next tick's frame (or the world's `finished` clock) arrives: the
//! world only moves on once it has every live agent's report, so by then they have all been
//! delivered.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use anyhow::{Context, anyhow};
use clap::Parser;
use stmr_metrics::{MetricsRow, Tracker};
use stmr_net::{
    Mode, ZenohArgs, collect_drops, fetch_scenario, init_logging, init_logging_to, payload, seconds, serve_drops,
    shutdown_signal,
};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{self, Key};
use stmr_proto::{AgentId, AttentionReport, ClockTick, PoseFrame, decode};
use stmr_rundir::metrics_csv::MetricsWriter;
use tracing::{info, warn};
use view::View;
use zenoh::Wait;
use zenoh::handlers::RingChannel;
use zenoh::sample::SampleKind;

mod compare;
mod dashboard;
mod report;
mod view;

#[derive(Debug, Parser)]
#[command(name = "stmr-monitor", version, about = "STMR swarm monitor: live, or a report from a recorded run")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    live: Args,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Recompute every metric of a recorded run from its `run.log` and write a report.
    Report(report::ReportArgs),
    /// Overlay the time series of several recorded runs in one set of plots.
    Compare(compare::CompareArgs),
}

/// The live monitor (no subcommand).
#[derive(Debug, clap::Args)]
struct Args {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Write the metrics of every complete tick to this CSV file on exit.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Exit when the world announces the end of the run.
    #[arg(long)]
    exit_when_done: bool,
    /// How long to wait for the world's scenario (s).
    #[arg(long, default_value_t = 60.0)]
    scenario_timeout: f64,
    /// Print one snapshot (after the first complete tick) and exit.
    #[arg(long)]
    once: bool,
    /// Print snapshots as JSON (one object per line), the same JSON the `monitor/report`
    /// queryable answers.
    #[arg(long)]
    json: bool,
    /// Plain lines once per second even when standard output is a terminal (no dashboard).
    #[arg(long)]
    plain: bool,
    /// Stop when standard input closes (set by `stmr up`).
    #[arg(long, hide = true)]
    parent_watch: bool,
}

impl Args {
    /// Whether the live view is the terminal dashboard.
    fn dashboard(&self) -> bool {
        !(self.plain || self.json || self.once) && std::io::stdout().is_terminal()
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The dashboard owns the terminal: log lines go into it (and to stderr once it closes).
    let logs = (cli.command.is_none() && cli.live.dashboard()).then(dashboard::LogBuffer::default);
    match &logs {
        Some(buffer) => {
            let buffer = buffer.clone();
            init_logging_to(move || buffer.writer());
        }
        None => init_logging(),
    }
    match cli.command {
        Some(Command::Report(args)) => return report::main(&args),
        Some(Command::Compare(args)) => return compare::main(&args),
        None => {}
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("stmr-monitor: error: tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result = runtime.block_on(run(cli.live, logs.clone()));
    if let Some(buffer) = logs {
        for line in buffer.last(usize::MAX) {
            eprintln!("{line}");
        }
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-monitor: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A decoded sample.
#[derive(Debug)]
enum Item {
    Frame(PoseFrame),
    Attention(AttentionReport),
    Clock(ClockTick),
}

/// Decode a sample of the swarm by its key; garbage is counted here, on Zenoh's thread, so it
/// never occupies the queue in front of real data.
fn decode_item(s: &zenoh::sample::Sample, drops: &SharedDrops) -> Option<Item> {
    let bytes = payload(s);
    let what = |what: &str, e: &dyn std::fmt::Display, why: &str| {
        if drops.count(what, why) {
            warn!(what, why, error = %e, "dropped a sample (further drops counted, logged at most every 5 s)");
        }
    };
    match keys::parse(s.key_expr().as_str()) {
        Ok((_, Key::Frame)) => match decode::<PoseFrame>(&bytes) {
            Ok(f) => Some(Item::Frame(f)),
            Err(e) => {
                what("frame", &e, e.label());
                None
            }
        },
        Ok((_, Key::Attention(id))) => match decode::<AttentionReport>(&bytes) {
            Ok(a) if a.agent == id => Some(Item::Attention(a)),
            Ok(a) => {
                what("attention", &a.agent, "id-mismatch");
                None
            }
            Err(e) => {
                what("attention", &e, e.label());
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
    reports: Vec<AttentionReport>,
}

/// Where the live view goes. Plain and JSON output skip a line equal to the one before (a
/// finished or stalled run does not repeat itself every second).
enum Output {
    Plain(String),
    Json(String),
    Dashboard(dashboard::Dashboard),
}

impl Output {
    /// Show the view (once per second).
    fn show(&mut self, view: &View) -> anyhow::Result<()> {
        let (last, line) = match self {
            Self::Plain(last) => (last, view.line()),
            Self::Json(last) => (last, Some(view.json().to_string())),
            Self::Dashboard(d) => return d.draw(view),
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

async fn run(args: Args, logs: Option<dashboard::LogBuffer>) -> anyhow::Result<()> {
    let swarm = args.zenoh.swarm()?;
    let session =
        zenoh::open(args.zenoh.config(Mode::Client)?).await.map_err(|e| anyhow!("opening zenoh session: {e}"))?;
    let result = live(&args, &session, &swarm, logs).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    result
}

/// The live monitor on an open session.
async fn live(
    args: &Args,
    session: &zenoh::Session,
    swarm: &stmr_proto::keys::Swarm,
    logs: Option<dashboard::LogBuffer>,
) -> anyhow::Result<()> {
    let err = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let shutdown = shutdown_signal(args.parent_watch);
    tokio::pin!(shutdown);
    let timeout = seconds("--scenario-timeout", args.scenario_timeout).map_err(|e| anyhow!(e))?;
    let scenario = tokio::select! {
        s = fetch_scenario(session, swarm, timeout) => s.map_err(|e| anyhow!(e))?,
        () = &mut shutdown => return Ok(()),
    };
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let mut tracker = Tracker::new(&ids);
    let drops = SharedDrops::default();
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Item>(65_536);
    let d = drops.clone();
    // Frames, attention reports and the clock only: commands are the world's business.
    let mut subscriptions = Vec::new();
    for key in [swarm.key(Key::Frame), swarm.wildcard(Key::Attention(0)), swarm.key(Key::Clock)] {
        let (d, tx) = (d.clone(), tx.clone());
        subscriptions.push(
            session
                .declare_subscriber(key)
                .callback(move |s| {
                    if let Some(item) = decode_item(&s, &d)
                        && tx.try_send(item).is_err()
                        && d.count("queue", "full")
                    {
                        warn!("monitor queue full: dropping samples");
                    }
                })
                .await
                .map_err(err)?,
        );
    }
    drop(tx);
    let alive = session
        .liveliness()
        .declare_subscriber(swarm.wildcard(Key::AliveAgent(0)))
        .history(true)
        .with(RingChannel::new(1024))
        .await
        .map_err(err)?;
    let mut view = View::new(swarm.as_str(), &scenario);
    // The current snapshot, served to any Zenoh client on `monitor/report`.
    let current = Arc::new(Mutex::new(view.json().to_string()));
    let served = current.clone();
    let _queryable = session
        .declare_queryable(swarm.key(Key::Report))
        .callback(move |q| {
            let text = served.lock().unwrap_or_else(PoisonError::into_inner).clone();
            if let Err(e) =
                q.reply(q.key_expr().clone(), text).encoding(zenoh::bytes::Encoding::APPLICATION_JSON).wait()
            {
                warn!(error = %e, "could not answer a report query");
            }
        })
        .await
        .map_err(err)?;
    let _drops_q = serve_drops(session, swarm, Key::MonitorDrops, drops.clone()).await.map_err(err)?;
    let _token = session.liveliness().declare_token(swarm.key(Key::AliveMonitor)).await.map_err(err)?;
    info!(swarm = %swarm, agents = scenario.agents, "monitor ready");
    // Every other process's drop counters, asked for once per second.
    let others = Arc::new(Mutex::new(view::DropTable::new()));
    let poll = {
        let (session, swarm, others, bad) = (session.clone(), swarm.clone(), others.clone(), drops.clone());
        let agents = scenario.agents;
        tokio::spawn(async move {
            loop {
                let table = collect_drops(&session, &swarm, agents, Duration::from_millis(500), &bad).await;
                *others.lock().unwrap_or_else(PoisonError::into_inner) = table;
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
    let mut output = match logs {
        Some(logs) => Output::Dashboard(dashboard::Dashboard::start(logs, quit_tx)?),
        None if args.json => Output::Json(String::new()),
        None => Output::Plain(String::new()),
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
    let mut rows: Vec<MetricsRow> = Vec::new();
    let mut live = std::collections::BTreeSet::new();
    let mut done = false;
    while !done {
        tokio::select! {
            () = &mut shutdown => break,
            _ = quit_rx.recv() => break,
            _ = refresh.tick(), if !args.once => {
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
                    Item::Frame(f) => {
                        let tick = f.tick;
                        // Reports of ticks before the first frame heard are from before this
                        // monitor's frame subscription reached the world: not drops, just
                        // before its time (a monitor joining, or the world's first publications
                        // racing the subscription's propagation).
                        if first_frame.is_none() {
                            first_frame = Some(tick);
                            pending.retain(|&t, _| t >= tick);
                        }
                        complete_before = Some(tick);
                        pending.entry(tick).or_default().frame = Some(f);
                    }
                    Item::Attention(a) => pending.entry(a.tick).or_default().reports.push(a),
                    Item::Clock(c) => {
                        view.mode = Some(c.mode);
                        view.ticks = c.ticks;
                        if c.finished {
                            view.finished = true;
                            complete_before = Some(c.tick + 1);
                            done = args.exit_when_done;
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
                    if rows.last().is_some_and(|r| r.tick >= tick) {
                        continue;
                    }
                    // Tracker nodes are the scenario's ids; keep reports in id order.
                    let mut reports = p.reports;
                    reports.sort_by_key(|r| r.agent);
                    reports.dedup_by_key(|r| r.agent);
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
                    *current.lock().unwrap_or_else(PoisonError::into_inner) = view.json().to_string();
                    rows.push(row);
                    if args.once {
                        done = true;
                    }
                }
            }
        }
    }
    poll.abort();
    update_drops(&mut view);
    drop(output); // restores the terminal before the last words
    if args.once || args.json {
        println!("{}", view.json());
    } else {
        if let Some(line) = view.line() {
            println!("final {line}");
        }
        for line in view.drop_lines() {
            println!("{line}");
        }
    }
    if let Some(path) = &args.out {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = MetricsWriter::new(BufWriter::new(file)).with_context(|| path.display().to_string())?;
        for r in &rows {
            w.write_row(r).with_context(|| path.display().to_string())?;
        }
        w.finish().with_context(|| path.display().to_string())?;
    }
    Ok(())
}
