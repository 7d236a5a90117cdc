//! `stmr bench`: the distributed runtime measured with real processes — lockstep speed,
//! real-time pose-to-command latency and missed ticks, and resident memory per agent process.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;
use stmr_config::Scenario;
use stmr_rundir::{RunDirError, Summary};

use crate::up::{UpOptions, up};

/// Why a benchmark could not be completed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// `stmr up` itself failed (its error, with its context).
    #[error("bench run with {agents} agents: {source}")]
    Up { agents: u32, source: crate::up::UpError },
    /// The run finished but some of its processes failed.
    #[error("bench run with {agents} agents failed: {failed:?}")]
    Failed { agents: u32, failed: Vec<(String, String)> },
    /// Its `summary.json` could not be read.
    #[error(transparent)]
    Summary(#[from] RunDirError),
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub scenario: Scenario,
    pub bin_dir: PathBuf,
    /// Scratch directory for the runs.
    pub out: PathBuf,
    pub lockstep: Vec<u32>,
    pub realtime: Vec<u32>,
    /// Simulated seconds per run.
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct LockstepRow {
    pub agents: u32,
    pub ticks: u64,
    pub simulated_s: f64,
    /// Wall time of the world's run loop (from tick 0 to the last tick).
    pub run_wall_s: f64,
    /// Simulated seconds per wall second of the run loop.
    pub speedup: f64,
    /// Wall time of the whole `stmr up`, start-up and shut-down included.
    pub total_wall_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RealtimeRow {
    pub agents: u32,
    pub rate_hz: f64,
    pub samples: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    pub missed_agent_ticks: u64,
    pub late_world_ticks: u64,
    /// Resident memory of the agent processes, sampled during the run (MiB).
    pub agent_rss_mean_mib: f64,
    pub agent_rss_max_mib: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub machine: String,
    pub cores: usize,
    pub scenario: String,
    pub lockstep: Vec<LockstepRow>,
    pub realtime: Vec<RealtimeRow>,
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_owned())
        })
        .unwrap_or_else(|| "unknown".to_owned())
}

/// Resident set sizes (KiB) of this process's children whose command line contains `needle`.
fn children_rss(needle: &str) -> Vec<u64> {
    let me = std::process::id().to_string();
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else { return out };
    for entry in dir.flatten() {
        let path = entry.path();
        let Ok(status) = std::fs::read_to_string(path.join("status")) else { continue };
        let field = |name: &str| status.lines().find(|l| l.starts_with(name)).and_then(|l| l.split_whitespace().nth(1));
        if field("PPid:") != Some(me.as_str()) {
            continue;
        }
        let cmdline = std::fs::read(path.join("cmdline")).unwrap_or_default();
        if !String::from_utf8_lossy(&cmdline).contains(needle) {
            continue;
        }
        if let Some(kb) = field("VmRSS:").and_then(|v| v.parse().ok()) {
            out.push(kb);
        }
    }
    out
}

async fn one_run(
    opts: &BenchOptions,
    agents: u32,
    realtime: bool,
    dir: &Path,
) -> Result<(Summary, f64, Vec<u64>), BenchError> {
    let mut scenario = opts.scenario.clone();
    scenario.agents = agents;
    scenario.duration = opts.seconds;
    let up_opts = UpOptions {
        scenario,
        out: dir.to_owned(),
        realtime,
        swarm: "bench".to_owned(),
        port: None,
        connect: None,
        bin_dir: opts.bin_dir.clone(),
        no_monitor: false,
        deadline_ms: None,
        announce: false,
    };
    let start = Instant::now();
    let samples = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let sink = samples.clone();
    let sampler = tokio::spawn(async move {
        loop {
            tokio::time::sleep(Duration::from_millis(500)).await;
            let rss = children_rss("stmr-agent");
            if rss.len() == agents as usize {
                sink.lock().unwrap_or_else(std::sync::PoisonError::into_inner).extend(rss);
            }
        }
    });
    let outcome = up(&up_opts, std::future::pending(), |_, _| {}).await;
    let total = start.elapsed().as_secs_f64();
    sampler.abort();
    let rss = samples.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone();
    let outcome = outcome.map_err(|source| BenchError::Up { agents, source })?;
    let summary = Summary::read(&outcome.summary);
    // A run that completed but was degraded (too many missed ticks, say) is still a measurement:
    // its figures say how degraded. Any other failure is not.
    let degraded_only = summary.as_ref().is_ok_and(|s| !s.healthy && s.runtime.is_some())
        && outcome.failed.iter().all(|(name, _)| name == "world");
    if !outcome.failed.is_empty() && !degraded_only {
        return Err(BenchError::Failed { agents, failed: outcome.failed });
    }
    Ok((summary?, total, rss))
}

/// Run every configured measurement.
pub async fn bench(opts: &BenchOptions, mut report_row: impl FnMut(&str)) -> Result<BenchReport, BenchError> {
    let mut lockstep = Vec::new();
    for &n in &opts.lockstep {
        let dir = opts.out.join(format!("lockstep-{n}"));
        let (s, total, _) = one_run(opts, n, false, &dir).await?;
        let ticks = s.ticks;
        let simulated = ticks as f64 * s.dt;
        let run = s.wall_seconds;
        let row = LockstepRow {
            agents: n,
            ticks,
            simulated_s: simulated,
            run_wall_s: run,
            speedup: simulated / run,
            total_wall_s: total,
        };
        report_row(&format!(
            "lockstep  N = {n:>4}: {:>7.1}x real time ({simulated} s in {run:.2} s; {total:.2} s with start-up)",
            row.speedup
        ));
        lockstep.push(row);
    }
    let mut realtime = Vec::new();
    for &n in &opts.realtime {
        let dir = opts.out.join(format!("realtime-{n}"));
        let (s, _, rss) = one_run(opts, n, true, &dir).await?;
        let l = s.runtime.as_ref().and_then(|rt| rt.latency.as_ref());
        let ms = |f: fn(&stmr_rundir::Latency) -> f64| l.map_or(f64::NAN, f);
        let mib = |kb: u64| kb as f64 / 1024.0;
        let row = RealtimeRow {
            agents: n,
            rate_hz: 1.0 / s.dt,
            samples: l.map_or(0, |l| l.samples),
            p50_ms: ms(|l| l.p50_ms),
            p99_ms: ms(|l| l.p99_ms),
            max_ms: ms(|l| l.max_ms),
            missed_agent_ticks: l.map_or(0, |l| l.missed_ticks),
            late_world_ticks: l.map_or(0, |l| l.late_world_ticks),
            agent_rss_mean_mib: if rss.is_empty() { f64::NAN } else { mib(rss.iter().sum::<u64>()) / rss.len() as f64 },
            agent_rss_max_mib: rss.iter().copied().max().map_or(f64::NAN, mib),
        };
        report_row(&format!(
            "realtime  N = {n:>4} at {:.0} Hz: p50 {:.2} ms, p99 {:.2} ms, max {:.1} ms, missed {} of {} agent-ticks, agent RSS {:.1} MiB (max {:.1})",
            row.rate_hz,
            row.p50_ms,
            row.p99_ms,
            row.max_ms,
            row.missed_agent_ticks,
            row.samples + row.missed_agent_ticks,
            row.agent_rss_mean_mib,
            row.agent_rss_max_mib
        ));
        realtime.push(row);
    }
    Ok(BenchReport {
        machine: cpu_model(),
        cores: std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
        scenario: opts.scenario.name.clone(),
        lockstep,
        realtime,
    })
}
