//! `stmr-monitor` (minimal live form): subscribes to the swarm's pose frames and attention
//! reports, computes the monitor library's metrics for every complete tick, prints one line per
//! second, and writes `metrics.csv` on exit.
//!
//! A tick is complete when the next tick's frame (or the world's `finished` clock) arrives: the
//! world only moves on once it has every live agent's report, so by then they have all been
//! delivered.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use clap::Parser;
use stmr_monitor::record::MetricsWriter;
use stmr_monitor::{MetricsRow, Tracker};
use stmr_proto::drops::Drops;
use stmr_proto::keys::{self, Key};
use stmr_proto::net::{Mode, ZenohArgs, fetch_scenario, init_logging, payload, shutdown_signal};
use stmr_proto::{AgentId, AttentionReport, ClockTick, PoseFrame, decode};
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::sample::SampleKind;

#[derive(Debug, Parser)]
#[command(name = "stmr-monitor", version, about = "Live STMR swarm monitor")]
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
    /// Stop when standard input closes (set by `stmr up`).
    #[arg(long, hide = true)]
    parent_watch: bool,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> ExitCode {
    init_logging();
    let args = Args::parse();
    match run(args).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-monitor: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[derive(Debug, Default)]
struct Pending {
    frame: Option<PoseFrame>,
    reports: Vec<AttentionReport>,
}

async fn run(args: Args) -> anyhow::Result<()> {
    let swarm = args.zenoh.swarm()?;
    let session =
        zenoh::open(args.zenoh.config(Mode::Client)?).await.map_err(|e| anyhow!("opening zenoh session: {e}"))?;
    let err = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let shutdown = shutdown_signal(args.parent_watch);
    tokio::pin!(shutdown);
    let scenario = tokio::select! {
        s = fetch_scenario(&session, &swarm, Duration::from_secs_f64(args.scenario_timeout)) => s.map_err(|e| anyhow!(e))?,
        () = &mut shutdown => return Ok(()),
    };
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let mut tracker = Tracker::new(&ids);
    let data = session.declare_subscriber(swarm.all()).with(RingChannel::new(4096)).await.map_err(err)?;
    let alive = session
        .liveliness()
        .declare_subscriber(swarm.wildcard(Key::AliveAgent(0)))
        .history(true)
        .with(RingChannel::new(1024))
        .await
        .map_err(err)?;
    let _token = session.liveliness().declare_token(swarm.key(Key::AliveMonitor)).await.map_err(err)?;
    info!(swarm = %swarm, agents = scenario.agents, "monitor ready");

    let mut drops = Drops::default();
    let mut pending: BTreeMap<u64, Pending> = BTreeMap::new();
    let mut rows: Vec<MetricsRow> = Vec::new();
    let mut live = std::collections::BTreeSet::new();
    let mut last_print = Instant::now();
    let mut done = false;
    while !done {
        tokio::select! {
            () = &mut shutdown => break,
            s = alive.recv_async() => {
                let Ok(s) = s else { break };
                if let Ok((_, Key::AliveAgent(a))) = keys::parse(s.key_expr().as_str()) {
                    if s.kind() == SampleKind::Put { live.insert(a); } else { live.remove(&a); }
                }
            }
            s = data.recv_async() => {
                let Ok(s) = s else { break };
                let bytes = payload(&s);
                let key = keys::parse(s.key_expr().as_str());
                let mut complete_before = None;
                match key {
                    Ok((_, Key::Frame)) => match decode::<PoseFrame>(&bytes) {
                        Ok(f) => {
                            let tick = f.tick;
                            complete_before = Some(tick);
                            pending.entry(tick).or_default().frame = Some(f);
                        }
                        Err(e) => { if drops.count("frame", e.label()) { warn!(error = %e, "dropped a frame"); } }
                    },
                    Ok((_, Key::Attention(id))) => match decode::<AttentionReport>(&bytes) {
                        Ok(a) if a.agent == id => pending.entry(a.tick).or_default().reports.push(a),
                        Ok(_) => { drops.count("attention", "id-mismatch"); }
                        Err(e) => { if drops.count("attention", e.label()) { warn!(error = %e, "dropped an attention report"); } }
                    },
                    Ok((_, Key::Clock)) => match decode::<ClockTick>(&bytes) {
                        Ok(c) if c.finished => { complete_before = Some(c.tick + 1); done = args.exit_when_done; }
                        Ok(_) => {}
                        Err(e) => { if drops.count("clock", e.label()) { warn!(error = %e, "dropped a clock tick"); } }
                    },
                    Ok(_) => {}
                    Err(e) => { if drops.count("key", "unknown") { warn!(error = %e, "sample on an unknown key"); } }
                }
                if let Some(limit) = complete_before {
                    while let Some(entry) = pending.first_entry() {
                        if *entry.key() >= limit { break; }
                        let (tick, p) = entry.remove_entry();
                        match p.frame {
                            Some(f) => {
                                // Tracker nodes are the scenario's ids; keep reports in id order.
                                let mut reports = p.reports;
                                reports.sort_by_key(|r| r.agent);
                                reports.dedup_by_key(|r| r.agent);
                                if rows.last().is_none_or(|r| r.tick < tick) {
                                    rows.push(tracker.observe(tick, f.stamp, &f.poses, &reports));
                                }
                            }
                            None => { drops.count("tick", "no-frame"); }
                        }
                    }
                }
                if last_print.elapsed() >= Duration::from_secs(1) {
                    last_print = Instant::now();
                    if let Some(r) = rows.last() {
                        println!(
                            "tick {:>6}  t {:>8.2} s  live {:>4}  lambda2 {:>8.4}  lambda2_union {:>8.4}  work {:>10.3}  polarisation {:.3}  drops {}",
                            r.tick, r.t, live.len(), r.lambda2, r.lambda2_union, r.attentional_work, r.polarisation, drops.total()
                        );
                    }
                }
            }
        }
    }
    if let Some(r) = rows.last() {
        println!(
            "final tick {}  t {:.2} s  lambda2 {:.4}  lambda2_union {:.4}  work {:.3}  polarisation {:.3}  drops {}",
            r.tick,
            r.t,
            r.lambda2,
            r.lambda2_union,
            r.attentional_work,
            r.polarisation,
            drops.total()
        );
    }
    if let Some(path) = &args.out {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = MetricsWriter::new(BufWriter::new(file)).with_context(|| path.display().to_string())?;
        for r in &rows {
            w.write_row(r).with_context(|| path.display().to_string())?;
        }
        w.finish().with_context(|| path.display().to_string())?;
    }
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    Ok(())
}
