//! `stmr bench`: the distributed runtime measured with real processes — lockstep speed,
//! real-time pose-to-command latency and missed ticks, and resident memory per agent process.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;
use stmr_config::Scenario;
use stmr_rundir::{RunDirError, Summary};

use crate::floor::Floor;
use crate::procstat::{self, Snapshot, Usage};
use stmr_run::up::{Topology, UpOptions, open_router, up};

/// Why a benchmark could not be completed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// `stmr up` itself failed (its error, with its context).
    #[error("bench run with {agents} agents: {source}")]
    Up { agents: u32, source: stmr_run::up::UpError },
    /// The run finished but some of its processes failed.
    #[error("bench run with {agents} agents failed: {failed:?}")]
    Failed { agents: u32, failed: Vec<(String, String)> },
    /// Its `summary.json` could not be read.
    #[error(transparent)]
    Summary(#[from] RunDirError),
    /// The Zenoh floor could not be measured.
    #[error("measuring the zenoh floor: {0}")]
    Floor(String),
    /// The in-process run a case is compared with failed.
    #[error("running stmr sim to compare: {0}")]
    Sim(String),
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
    /// Where the runs' router lives.
    pub topology: Topology,
    /// TCP port of every run's router (runs are one after another); `None`: a free one each.
    pub port: Option<u16>,
    /// Run secured (`stmr up --secure`): TLS and access control on loopback.
    pub secure: bool,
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
    /// Wall time per tick of the run loop (ms).
    pub tick_ms: f64,
    /// The floor's round trip (of the run's topology) over the tick's wall time: 1 would be a
    /// tick costing one round trip.
    pub of_floor: f64,
    /// Wall time of a tick in round trips of the floor (1 / `of_floor`).
    pub round_trips_per_tick: f64,
    pub steady: Option<Steady>,
}

/// What the processes of a run used in its steady state: from 20 % to 90 % of its ticks, so that
/// start-up and shut-down are left out.
#[derive(Debug, Clone, Serialize)]
pub struct Steady {
    pub from_tick: u64,
    pub to_tick: u64,
    pub agent_ticks: u64,
    /// Wall time between the two ticks (s) and the simulated time per wall second over it: the
    /// speed without start-up and shut-down.
    pub wall_s: f64,
    pub speedup: f64,
    /// CPU time of every process of the run (agents, world, monitor, launcher with its router)
    /// per agent-tick (µs).
    pub cpu_per_agent_tick_us: f64,
    /// The agent processes' CPU time per agent-tick (µs).
    pub agent_cpu_per_agent_tick_us: f64,
    /// The world's and the router's (the launcher's) CPU time per tick (ms).
    pub fixed_cpu_per_tick_ms: f64,
    /// The monitor's CPU time per tick (ms).
    pub monitor_cpu_per_tick_ms: f64,
    /// The agent processes' context switches per agent-tick.
    pub agent_switches_per_agent_tick: f64,
    /// The world's and the launcher's context switches per tick.
    pub fixed_switches_per_tick: f64,
    /// The monitor's context switches per tick.
    pub monitor_switches_per_tick: f64,
    /// Every process group's usage over the window.
    pub by_process: std::collections::BTreeMap<String, UsageRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct UsageRow {
    pub processes: usize,
    pub cpu_s: f64,
    pub voluntary_switches: u64,
    pub involuntary_switches: u64,
}

pub(crate) fn steady(agents: u32, dt: f64, a: &Mark, b: &Mark) -> Option<Steady> {
    let ticks = b.0.checked_sub(a.0).filter(|&t| t > 0)?;
    let wall_s = b.2.duration_since(a.2).as_secs_f64();
    let used = procstat::between(&a.1, &b.1);
    let get = |k: &str| used.get(k).copied().unwrap_or_default();
    let (agent, world, launcher, monitor) =
        (get("stmr-agent"), get("stmr-world"), get("launcher"), get("stmr-monitor"));
    let mut all = Usage::default();
    for u in used.values() {
        all.add(*u);
    }
    let agent_ticks = ticks * u64::from(agents);
    let per_tick = |u: Usage| u.cpu_s * 1e3 / ticks as f64;
    Some(Steady {
        from_tick: a.0,
        to_tick: b.0,
        agent_ticks,
        wall_s,
        speedup: if wall_s > 0.0 { ticks as f64 * dt / wall_s } else { f64::NAN },
        cpu_per_agent_tick_us: all.cpu_s * 1e6 / agent_ticks as f64,
        agent_cpu_per_agent_tick_us: agent.cpu_s * 1e6 / agent_ticks as f64,
        fixed_cpu_per_tick_ms: per_tick(world) + per_tick(launcher),
        monitor_cpu_per_tick_ms: per_tick(monitor),
        agent_switches_per_agent_tick: agent.switches() as f64 / agent_ticks as f64,
        fixed_switches_per_tick: (world.switches() + launcher.switches()) as f64 / ticks as f64,
        monitor_switches_per_tick: monitor.switches() as f64 / ticks as f64,
        by_process: used
            .iter()
            .map(|(k, u)| {
                let processes = procstat::processes(&b.1, k);
                (
                    k.clone(),
                    UsageRow {
                        processes,
                        cpu_s: u.cpu_s,
                        voluntary_switches: u.voluntary,
                        involuntary_switches: u.involuntary,
                    },
                )
            })
            .collect(),
    })
}

fn steady_line(s: Option<&Steady>) -> String {
    s.map_or_else(String::new, |s| {
        format!(
            "\n                  steady state (ticks {}–{}): {:.1}x real time; {:.0} µs CPU per agent-tick ({:.0} in agents), world+router {:.2} ms/tick, monitor {:.2} ms/tick; {:.1} switches per agent-tick, {:.1} per tick fixed",
            s.from_tick,
            s.to_tick,
            s.speedup,
            s.cpu_per_agent_tick_us,
            s.agent_cpu_per_agent_tick_us,
            s.fixed_cpu_per_tick_ms,
            s.monitor_cpu_per_tick_ms,
            s.agent_switches_per_agent_tick,
            s.fixed_switches_per_tick + s.monitor_switches_per_tick,
        )
    })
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
    /// Resident memory of the agent processes, sampled at both ends of the steady state (MiB).
    /// Most of it is the pages of the `stmr-agent` executable, which all agents share.
    pub agent_rss_mean_mib: f64,
    pub agent_rss_max_mib: f64,
    /// The agents' proportional set size: shared pages divided among the processes that map
    /// them (MiB), what each agent adds to the machine.
    pub agent_pss_mean_mib: f64,
    /// The agents' anonymous memory (heap and stacks, MiB).
    pub agent_anon_mean_mib: f64,
    pub steady: Option<Steady>,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub machine: String,
    pub cores: usize,
    pub scenario: String,
    /// Where the runs' router was.
    pub topology: Topology,
    /// Round trips through the same router set-up as the runs.
    pub floors: Floors,
    pub lockstep: Vec<LockstepRow>,
    pub realtime: Vec<RealtimeRow>,
}

/// The processor's model name, from `/proc/cpuinfo`.
#[must_use]
pub fn machine() -> String {
    cpu_model()
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_owned())
        })
        .unwrap_or_else(|| "unknown".to_owned())
}

/// Memory of one process (KiB), from `/proc/<pid>/smaps_rollup`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Memory {
    pub rss: u64,
    pub pss: u64,
    pub anon: u64,
}

impl Memory {
    /// Process `pid`'s, or `None` when it is gone.
    pub(crate) fn of(pid: u32) -> Option<Self> {
        let rollup = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
        let kb = |field: &str| -> Option<u64> {
            rollup.lines().find(|l| l.starts_with(field))?.split_whitespace().nth(1)?.parse().ok()
        };
        Some(Self { rss: kb("Rss:")?, pss: kb("Pss:")?, anon: kb("Anonymous:")? })
    }
}

/// The memory of this run's processes of executable `name` (see [`procstat::run_processes`]).
fn children_memory(name: &str) -> Vec<Memory> {
    procstat::run_processes().remove(name).unwrap_or_default().into_iter().filter_map(Memory::of).collect()
}

/// The `stmr up` of one measured run: the bench's scenario with `agents` for `seconds`, with a
/// monitor, on the bench's topology.
pub(crate) fn run_options(
    opts: &BenchOptions,
    agents: u32,
    seconds: f64,
    realtime: bool,
    dir: &Path,
    swarm: &str,
) -> UpOptions {
    let mut scenario = opts.scenario.clone();
    scenario.agents = agents;
    scenario.duration = seconds;
    UpOptions {
        scenario,
        out: dir.to_owned(),
        realtime,
        swarm: swarm.to_owned(),
        port: opts.port,
        connect: None,
        connect_timeout: stmr_net::DEFAULT_CONNECT_TIMEOUT,
        topology: opts.topology,
        bin_dir: opts.bin_dir.clone(),
        no_monitor: false,
        dashboard: false,
        web: None,
        deadline_ms: None,
        announce: false,
        secure: opts.secure,
        link_limit: stmr_net::LINK_LIMIT_HZ,
    }
}

/// A tick of a run, every process's usage then, and when.
pub(crate) type Mark = (u64, Snapshot, Instant);

async fn one_run(
    opts: &BenchOptions,
    agents: u32,
    realtime: bool,
    dir: &Path,
) -> Result<(Summary, f64, Vec<Memory>, Option<Steady>), BenchError> {
    let up_opts = run_options(opts, agents, opts.seconds, realtime, dir, "bench");
    let start = Instant::now();
    // Snapshots of every process's usage at 20 % and 90 % of the ticks, and the agents' resident
    // memory at both (sampled there only, so that measuring costs nothing in between).
    let mut marks: Vec<Mark> = Vec::new();
    let mut mem = Vec::new();
    let outcome = up(&up_opts, std::future::pending(), |tick, ticks| {
        let due = match marks.len() {
            0 => ticks / 5,
            1 => ticks * 9 / 10,
            _ => return,
        };
        if ticks > 0 && tick >= due {
            // Outside the window: before its start, after its end.
            let first = marks.is_empty();
            if !first {
                marks.push((tick, procstat::snapshot(), Instant::now()));
            }
            let now = children_memory("stmr-agent");
            if now.len() == agents as usize {
                mem.extend(now);
            }
            if first {
                marks.push((tick, procstat::snapshot(), Instant::now()));
            }
        }
    })
    .await;
    let total = start.elapsed().as_secs_f64();
    let steady = match marks.as_slice() {
        [a, b] => steady(agents, opts.scenario.dt, a, b),
        _ => None,
    };
    let outcome = outcome.map_err(|source| BenchError::Up { agents, source })?;
    let summary = Summary::read(&outcome.summary);
    // A run that completed but was degraded (too many missed ticks, say) is still a measurement:
    // its figures say how degraded. Any other failure is not.
    let degraded_only = summary.as_ref().is_ok_and(|s| !s.healthy && s.runtime.is_some())
        && outcome.failed.iter().all(|(name, _)| name == "world");
    if !outcome.failed.is_empty() && !degraded_only {
        return Err(BenchError::Failed { agents, failed: outcome.failed });
    }
    Ok((summary?, total, mem, steady))
}

/// Run every configured measurement.
pub async fn bench(opts: &BenchOptions, mut report_row: impl FnMut(&str)) -> Result<BenchReport, BenchError> {
    let floors = measure_floors(&opts.bin_dir, 2000, opts.port).await?;
    report_row(&format!(
        "the floor is Zenoh's own cost: one round trip of a {}-byte put (a 20-agent frame's size) between two processes, with nothing else running; a lockstep tick costs at least one (the world's frame out, the agents' commands back)",
        crate::floor::PAYLOAD
    ));
    for (what, f) in [
        ("a client and the router's process          ", floors.to_router),
        ("the same, one round trip every 50 ms       ", floors.to_router_paced),
        ("two clients through the router             ", floors.via_router),
    ] {
        report_row(&format!(
            "zenoh floor, {what}: round trip p50 {:.3} ms, p99 {:.3} ms; CPU per round trip: the echo {:.0} µs ({:.1} switches), the router's process {:.0} µs ({} round trips)",
            f.p50_ms,
            f.p99_ms,
            f.echo_cpu_per_round_trip_us,
            f.echo_switches_per_round_trip,
            f.router_cpu_per_round_trip_us,
            f.round_trips
        ));
    }
    let floor = *floors.of(opts.topology);
    let mut lockstep = Vec::new();
    for &n in &opts.lockstep {
        let dir = opts.out.join(format!("lockstep-{n}"));
        let (s, total, _, steady) = one_run(opts, n, false, &dir).await?;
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
            tick_ms: run * 1e3 / ticks.max(1) as f64,
            of_floor: floor.p50_ms / (run * 1e3 / ticks.max(1) as f64),
            round_trips_per_tick: (run * 1e3 / ticks.max(1) as f64) / floor.p50_ms,
            steady,
        };
        report_row(&format!(
            "lockstep  N = {n:>4}: {:>7.1}x real time over the run loop ({simulated} s in {run:.2} s; {total:.2} s with start-up and shut-down); {:.2} ms per tick = {:.1} round trips of the floor{}",
            row.speedup,
            row.tick_ms,
            row.round_trips_per_tick,
            steady_line(row.steady.as_ref()),
        ));
        lockstep.push(row);
    }
    let mut realtime = Vec::new();
    for &n in &opts.realtime {
        let dir = opts.out.join(format!("realtime-{n}"));
        let (s, _, mem, steady) = one_run(opts, n, true, &dir).await?;
        let l = s.runtime.as_ref().and_then(|rt| rt.latency.as_ref());
        let ms = |f: fn(&stmr_rundir::Latency) -> f64| l.map_or(f64::NAN, f);
        let mib = |kb: u64| kb as f64 / 1024.0;
        let mean = |f: &dyn Fn(&Memory) -> u64| {
            if mem.is_empty() { f64::NAN } else { mib(mem.iter().map(f).sum::<u64>()) / mem.len() as f64 }
        };
        let row = RealtimeRow {
            agents: n,
            rate_hz: 1.0 / s.dt,
            samples: l.map_or(0, |l| l.samples),
            p50_ms: ms(|l| l.p50_ms),
            p99_ms: ms(|l| l.p99_ms),
            max_ms: ms(|l| l.max_ms),
            missed_agent_ticks: l.map_or(0, |l| l.missed_ticks),
            late_world_ticks: l.map_or(0, |l| l.late_world_ticks),
            agent_rss_mean_mib: mean(&|m| m.rss),
            agent_rss_max_mib: mem.iter().map(|m| m.rss).max().map_or(f64::NAN, mib),
            agent_pss_mean_mib: mean(&|m| m.pss),
            agent_anon_mean_mib: mean(&|m| m.anon),
            steady,
        };
        report_row(&format!(
            "realtime  N = {n:>4} at {:.0} Hz: p50 {:.2} ms, p99 {:.2} ms, max {:.1} ms, missed {} of {} agent-ticks, agent RSS {:.1} MiB (max {:.1}; PSS {:.1}, anonymous {:.1}){}",
            row.rate_hz,
            row.p50_ms,
            row.p99_ms,
            row.max_ms,
            row.missed_agent_ticks,
            row.samples + row.missed_agent_ticks,
            row.agent_rss_mean_mib,
            row.agent_rss_max_mib,
            row.agent_pss_mean_mib,
            row.agent_anon_mean_mib,
            steady_line(row.steady.as_ref()),
        ));
        realtime.push(row);
    }
    Ok(BenchReport {
        machine: cpu_model(),
        cores: std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
        scenario: opts.scenario.name.clone(),
        topology: opts.topology,
        floors,
        lockstep,
        realtime,
    })
}

/// The floors of both topologies, in one router like `stmr up`'s.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Floors {
    /// A client process and the process hosting the router (the echo is the router's own
    /// subscriber): a tick's path when the world hosts the router.
    pub to_router: Floor,
    /// Two client processes through the router: a tick's path when the router is a process of
    /// its own.
    pub via_router: Floor,
    /// As `to_router`, one round trip every 50 ms: a real-time tick's path at 20 Hz.
    pub to_router_paced: Floor,
}

impl Floors {
    /// The floor of a run with this topology.
    #[must_use]
    pub fn of(&self, topology: Topology) -> &Floor {
        match topology {
            Topology::World => &self.to_router,
            Topology::Launcher => &self.via_router,
        }
    }
}

/// The floors: an embedded router like `stmr up`'s, `stmr floor --role echo` client processes
/// (with an agent's Zenoh runtimes), and a pinger in the router's own session or in a second
/// client process.
pub async fn measure_floors(bin_dir: &Path, count: u64, port: Option<u16>) -> Result<Floors, BenchError> {
    let err = |e: &dyn std::fmt::Display| BenchError::Floor(e.to_string());
    let (router, port) = open_router(port).await.map_err(|e| err(&e))?;
    let exe = bin_dir.join(format!("stmr{}", std::env::consts::EXE_SUFFIX));
    let client = |role: &str, swarm: &str, count: u64| {
        let mut c = tokio::process::Command::new(&exe);
        c.args(["floor", "--connect", &format!("tcp/127.0.0.1:{port}"), "--swarm", swarm, "--role", role])
            .args(["--count", &count.to_string(), "--parent-watch"])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .kill_on_drop(true);
        c.spawn().map_err(|e| err(&format!("starting {}: {e}", exe.display())))
    };
    let series = |swarm: &'static str, count: u64, gap_ms: u64| {
        let (router, client) = (router.clone(), &client);
        async move {
            let mut echo = client("echo", swarm, 0)?;
            let pid = echo.id().unwrap_or(0);
            // The echo's usage and this process's (the router's, and the pinger's when it is
            // the router's own session), at the start and the end of the series.
            let me = std::process::id();
            let mut marks = Vec::new();
            let mut mark = || marks.extend(procstat::usage(pid).zip(procstat::usage(me)));
            let rtts = if swarm.ends_with("via") {
                // The pinger's whole life: its warm-up (a tenth more round trips) is counted in.
                mark();
                let out = client("ping", swarm, count)?.wait_with_output().await.map_err(|e| err(&e))?;
                mark();
                if !out.status.success() {
                    return Err(err(&format!("stmr floor --role ping: {}", out.status)));
                }
                serde_json::from_slice::<Vec<f64>>(&out.stdout)
                    .map_err(|e| err(&format!("reading the pinger's figures: {e}")))?
            } else {
                let gap = Duration::from_millis(gap_ms);
                crate::floor::ping(&router, swarm, count, gap, mark).await.map_err(|e| err(&e))?
            };
            drop(echo.stdin.take());
            let _ = tokio::time::timeout(Duration::from_secs(3), echo.wait()).await;
            let _ = echo.kill().await;
            let (used, router_used) = match marks.as_slice() {
                [(a, ra), (b, rb)] => (Some(b.since(a)), Some(rb.since(ra))),
                _ => (None, None),
            };
            let n = if swarm.ends_with("via") { count + count / 10 } else { count }.max(1) as f64;
            let l = stmr_rundir::Latency::from_samples(rtts, 0, 0);
            let (p50_ms, p99_ms) = (l.p50_ms, l.p99_ms);
            Ok(Floor {
                round_trips: count,
                gap_ms: gap_ms as f64,
                p50_ms,
                p99_ms,
                echo_cpu_per_round_trip_us: used.map_or(f64::NAN, |u| u.cpu_s * 1e6 / n),
                echo_switches_per_round_trip: used.map_or(f64::NAN, |u| u.switches() as f64 / n),
                router_cpu_per_round_trip_us: router_used.map_or(f64::NAN, |u| u.cpu_s * 1e6 / n),
            })
        }
    };
    let to_router = series("floor-to", count, 0).await;
    let to_router_paced = series("floor-paced", 100, 50).await;
    let via_router = series("floor-via", count, 0).await;
    let _ = router.close().await;
    Ok(Floors { to_router: to_router?, to_router_paced: to_router_paced?, via_router: via_router? })
}

/// Resident memory of one group of a run's processes at one moment (MiB).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct GroupMemory {
    pub processes: usize,
    pub rss_max_mib: f64,
    pub rss_mean_mib: f64,
}

fn group_memory(name: &str) -> GroupMemory {
    let m = children_memory(name);
    let mib = |kib: u64| kib as f64 / 1024.0;
    GroupMemory {
        processes: m.len(),
        rss_max_mib: m.iter().map(|x| mib(x.rss)).fold(0.0, f64::max),
        rss_mean_mib: if m.is_empty() { 0.0 } else { m.iter().map(|x| mib(x.rss)).sum::<f64>() / m.len() as f64 },
    }
}

/// What a long real-time run did: its ticks, what was missed and dropped, and every process
/// group's resident memory near its start (5 % of the ticks) and its end (95 %).
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub agents: u32,
    pub minutes: f64,
    pub ticks: u64,
    pub agent_ticks: u64,
    pub missed_agent_ticks: u64,
    pub late_world_ticks: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    pub dropped_total: u64,
    pub healthy: bool,
    pub problems: Vec<String>,
    /// `stmr-world`, `stmr-monitor`, `stmr-agent`: (near the start, near the end).
    pub memory: std::collections::BTreeMap<String, (GroupMemory, GroupMemory)>,
    pub machine: String,
    pub cores: usize,
}

/// `stmr bench --soak`: one real-time run of `agents` for `minutes`.
pub async fn soak(opts: &BenchOptions, agents: u32, minutes: f64) -> Result<SoakReport, BenchError> {
    let dir = opts.out.join(format!("soak-{agents}"));
    let up_opts = run_options(opts, agents, minutes * 60.0, true, &dir, "soak");
    const GROUPS: [&str; 3] = ["stmr-world", "stmr-monitor", "stmr-agent"];
    let mut marks: Vec<Vec<GroupMemory>> = Vec::new();
    let outcome = up(&up_opts, std::future::pending(), |tick, ticks| {
        let due = match marks.len() {
            0 => ticks / 20,
            1 => ticks * 19 / 20,
            _ => return,
        };
        if ticks > 0 && tick >= due {
            marks.push(GROUPS.iter().map(|g| group_memory(g)).collect());
        }
    })
    .await
    .map_err(|source| BenchError::Up { agents, source })?;
    let summary = Summary::read(&outcome.summary)?;
    let degraded_only = !summary.healthy && outcome.failed.iter().all(|(name, _)| name == "world");
    if !outcome.failed.is_empty() && !degraded_only {
        return Err(BenchError::Failed { agents, failed: outcome.failed });
    }
    let Some(runtime) = summary.runtime.clone() else {
        return Err(BenchError::Failed {
            agents,
            failed: vec![("world".to_owned(), "no runtime in summary.json".to_owned())],
        });
    };
    let latency = runtime.latency.clone().unwrap_or_else(|| stmr_rundir::Latency::from_samples(Vec::new(), 0, 0));
    let mut memory = std::collections::BTreeMap::new();
    if let [start, end] = marks.as_slice() {
        for (i, g) in GROUPS.iter().enumerate() {
            memory.insert((*g).to_owned(), (start[i], end[i]));
        }
    }
    Ok(SoakReport {
        agents,
        minutes,
        ticks: summary.ticks,
        agent_ticks: (summary.ticks + 1) * u64::from(agents),
        missed_agent_ticks: latency.missed_ticks,
        late_world_ticks: latency.late_world_ticks,
        p50_ms: latency.p50_ms,
        p99_ms: latency.p99_ms,
        max_ms: latency.max_ms,
        dropped_total: runtime.dropped_total,
        healthy: summary.healthy,
        problems: runtime.problems,
        memory,
        machine: cpu_model(),
        cores: std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
    })
}
