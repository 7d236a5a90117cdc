//! `stmr bench --processes`: the distributed runtime as N grows, one process per agent. Each case
//! is a lockstep `stmr up` of N agent processes at the scenario's density (the initial square's
//! side scaled by √(N/N₀)) with a vision range, the agents taking the whole frame or their near
//! frames; no monitor (its cost is the other rows'). Measured: start-up until the first tick,
//! speed, CPU and the TCP bytes the agents received per agent-tick in the steady state, and the
//! memory of every process.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;
use stmr_config::Scenario;
use stmr_config::scenario::Frames;
use stmr_proto::Neighbourhoods;
use stmr_rundir::Summary;

use crate::bench::{BenchError, BenchOptions, Memory, Steady, run_options, steady};
use crate::procstat::{self, Snapshot};

/// One measured case.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessCase {
    pub agents: u32,
    /// `full` or `near`.
    pub frames: String,
    pub range_m: f64,
    pub side_m: f64,
    pub ticks: u64,
    /// Poses per agent's frame, itself included, over the run (the whole frame: N).
    pub poses_per_frame: f64,
    /// From starting `stmr up` to the world's first tick (s): every process started, connected
    /// and announced.
    pub startup_s: f64,
    /// The world's run loop (s) and simulated seconds per wall second over it.
    pub run_wall_s: f64,
    pub speedup: f64,
    /// `None` when the window could not be measured (the launcher heard the clock late).
    pub steady: Option<Steady>,
    /// TCP payload the agent processes received per agent-tick in the steady state (bytes, Zenoh's
    /// framing included), from the kernel's count of each socket (`ss`); `None` without `ss`.
    pub received_per_agent_tick: Option<f64>,
    /// Whether the run's trajectories and metrics are byte for byte `stmr sim`'s of the same
    /// scenario (run in this process after the case).
    pub identical_to_sim: bool,
    /// Memory at 90 % of the run, per process group: the agents, the world (with its router),
    /// the launcher.
    pub memory: BTreeMap<String, GroupMemory>,
    pub rss_total_mib: f64,
    pub pss_total_mib: f64,
}

/// Memory of a group of processes (MiB).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct GroupMemory {
    pub processes: usize,
    pub rss_total_mib: f64,
    pub pss_total_mib: f64,
    pub rss_mean_mib: f64,
    pub pss_mean_mib: f64,
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct ProcessRequest {
    pub agents: Vec<u32>,
    pub frames: Vec<Frames>,
    /// The vision range (m).
    pub range: f64,
}

/// The frames' name in the report.
#[must_use]
pub fn frames_name(f: Frames) -> &'static str {
    match f {
        Frames::Full => "full",
        Frames::Near => "near",
        Frames::Auto => "auto",
    }
}

/// Memory of this process and its children, by group.
fn memory() -> BTreeMap<String, GroupMemory> {
    procstat::run_processes()
        .into_iter()
        .map(|(name, pids)| {
            let each: Vec<Memory> = pids.into_iter().filter_map(Memory::of).collect();
            let mib = |f: fn(&Memory) -> u64| each.iter().map(f).sum::<u64>() as f64 / 1024.0;
            let mean = |total: f64| if each.is_empty() { f64::NAN } else { total / each.len() as f64 };
            let (r, p) = (mib(|m| m.rss), mib(|m| m.pss));
            (
                name,
                GroupMemory {
                    processes: each.len(),
                    rss_total_mib: r,
                    pss_total_mib: p,
                    rss_mean_mib: mean(r),
                    pss_mean_mib: mean(p),
                },
            )
        })
        .collect()
}

/// Poses per agent-frame over a run: N with whole frames, each agent's neighbourhood with near
/// ones (from its run log).
fn poses_per_frame(dir: &Path, range: Option<f64>) -> Option<f64> {
    let log = stmr_rundir::runlog::read_log(std::fs::File::open(dir.join("run.log")).ok()?).ok()?;
    let (mut poses, mut frames) = (0usize, 0usize);
    let mut idx = Vec::new();
    for f in log.frames() {
        match range {
            None => {
                poses += f.poses.len() * f.poses.len();
                frames += f.poses.len();
            }
            Some(r) => {
                let n = Neighbourhoods::new(f, r);
                for p in &f.poses {
                    n.indices(f, p.agent, &mut idx);
                    poses += idx.len();
                    frames += 1;
                }
            }
        }
    }
    (frames > 0).then(|| poses as f64 / frames as f64)
}

/// The case's scenario: the bench's, at `agents` with its density kept, the range and `frames`.
fn case_scenario(base: &Scenario, agents: u32, range: f64, frames: Frames) -> Scenario {
    let mut s = base.clone();
    s.initial.side = crate::scale::scaled_side(base, agents);
    s.agents = agents;
    s.sensing.range = Some(range);
    s.sensing.frames = frames;
    s
}

/// Whether the run in `dir` is `stmr sim`'s of `scenario`, byte for byte (its `trajectories.csv`
/// and `metrics.csv`), the simulation run here into a scratch directory.
fn identical_to_sim(scenario: &Scenario, dir: &Path) -> Result<bool, BenchError> {
    let scratch = std::env::temp_dir().join(format!("stmr-bench-sim-{}-{}", std::process::id(), scenario.agents));
    // A scratch directory of ours from an earlier case that failed.
    let _ = std::fs::remove_dir_all(&scratch);
    let result = stmr_run::simulate::simulate_to_dir(scenario, &scratch, 0, |_| {});
    let same = result.map(|_| {
        ["trajectories.csv", "metrics.csv"].iter().all(|f| {
            let (a, b) = (std::fs::read(scratch.join(f)), std::fs::read(dir.join(f)));
            matches!((a, b), (Ok(a), Ok(b)) if a == b)
        })
    });
    let _ = std::fs::remove_dir_all(&scratch);
    same.map_err(|e| BenchError::Sim(e.to_string()))
}

/// A moment of a case: the tick, every thread's usage, the agents' TCP bytes received, when.
struct Mark {
    tick: u64,
    usage: Snapshot,
    received: Option<u64>,
    at: Instant,
}

/// One case, in `dir`.
async fn one_case(
    opts: &BenchOptions,
    agents: u32,
    range: f64,
    frames: Frames,
    dir: &Path,
) -> Result<ProcessCase, BenchError> {
    let scenario = case_scenario(&opts.scenario, agents, range, frames);
    let mut up_opts = run_options(opts, agents, opts.seconds, false, dir, "bench");
    up_opts.scenario = scenario.clone();
    up_opts.scenario.duration = opts.seconds;
    up_opts.no_monitor = true;
    let start = Instant::now();
    let mut first_tick: Option<f64> = None;
    let mut marks: Vec<Mark> = Vec::new();
    let mut mem = BTreeMap::new();
    let outcome = stmr_run::up::up(&up_opts, std::future::pending(), |tick, ticks| {
        first_tick.get_or_insert_with(|| start.elapsed().as_secs_f64());
        let due = match marks.len() {
            0 => ticks / 5,
            1 => ticks * 9 / 10,
            _ => return,
        };
        if ticks > 0 && tick >= due {
            // Read outside the window: the memory after the second mark.
            marks.push(Mark {
                tick,
                usage: procstat::snapshot(),
                received: procstat::tcp_received("stmr-agent"),
                at: Instant::now(),
            });
            if marks.len() == 2 {
                mem = memory();
            }
        }
    })
    .await;
    let outcome = outcome.map_err(|source| BenchError::Up { agents, source })?;
    if !outcome.failed.is_empty() {
        return Err(BenchError::Failed { agents, failed: outcome.failed });
    }
    let s = Summary::read(&outcome.summary)?;
    // The marks are taken when the launcher hears the clock: on a starved machine it may hear
    // both late, at the end of a short run, and the window between them is then no window. A
    // window less than half as long as its ticks took on average is not measured.
    let tick_s = s.wall_seconds / s.ticks.max(1) as f64;
    let on_time = |a: &Mark, b: &Mark| {
        b.at.duration_since(a.at).as_secs_f64() >= 0.5 * b.tick.saturating_sub(a.tick) as f64 * tick_s
    };
    let (steady_state, received) = match marks.as_slice() {
        [a, b] if on_time(a, b) => {
            let st = steady(agents, s.dt, &(a.tick, a.usage.clone(), a.at), &(b.tick, b.usage.clone(), b.at));
            let bytes = a.received.zip(b.received).map(|(x, y)| y.saturating_sub(x));
            let per = st.as_ref().and_then(|st| bytes.map(|b| b as f64 / st.agent_ticks.max(1) as f64));
            (st, per)
        }
        _ => (None, None),
    };
    let near = (scenario.sensing.near_frames().is_some()).then_some(range);
    let identical = identical_to_sim(&up_opts.scenario, dir)?;
    let simulated = s.ticks as f64 * s.dt;
    Ok(ProcessCase {
        agents,
        frames: frames_name(frames).to_owned(),
        range_m: range,
        side_m: scenario.initial.side,
        ticks: s.ticks,
        poses_per_frame: poses_per_frame(dir, near).unwrap_or(f64::NAN),
        startup_s: first_tick.unwrap_or(f64::NAN),
        run_wall_s: s.wall_seconds,
        speedup: simulated / s.wall_seconds,
        steady: steady_state,
        received_per_agent_tick: received,
        identical_to_sim: identical,
        rss_total_mib: mem.values().map(|m: &GroupMemory| m.rss_total_mib).sum(),
        pss_total_mib: mem.values().map(|m| m.pss_total_mib).sum(),
        memory: mem,
    })
}

/// Every case of `req`, smallest N first, each frame scheme in turn; `row` gets each case's line
/// as it is measured.
///
/// # Errors
/// A case that failed (its processes, or its run directory).
pub async fn run(
    opts: &BenchOptions,
    req: &ProcessRequest,
    mut row: impl FnMut(&str),
) -> Result<Vec<ProcessCase>, BenchError> {
    let mut cases = Vec::new();
    for &n in &req.agents {
        for &frames in &req.frames {
            let dir = opts.out.join(format!("processes-{n}-{}", frames_name(frames)));
            let c = one_case(opts, n, req.range, frames, &dir).await?;
            row(&line(&c));
            cases.push(c);
        }
    }
    Ok(cases)
}

/// A case as one line of the table.
#[must_use]
pub fn line(c: &ProcessCase) -> String {
    let agents_mem = c.memory.get("stmr-agent").copied().unwrap_or_default();
    let steady = c.steady.as_ref().map_or_else(
        || "the steady state not measured (the launcher heard the clock late: run longer)".to_owned(),
        |s| {
            format!(
                "{:.2}x steady; {:.0} µs CPU per agent-tick ({:.0} in agents), world+router {:.1} ms/tick",
                s.speedup, s.cpu_per_agent_tick_us, s.agent_cpu_per_agent_tick_us, s.fixed_cpu_per_tick_ms
            )
        },
    );
    format!(
        "N = {:>4} {:<4} frames ({:.0} poses each): start-up {:.1} s; {:.2}x real time ({steady}); {} B received per agent-tick; memory RSS {:.0} MiB, PSS {:.0} MiB in all (an agent: RSS {:.1}, PSS {:.1}); {}",
        c.agents,
        c.frames,
        c.poses_per_frame,
        c.startup_s,
        c.speedup,
        c.received_per_agent_tick.map_or_else(|| "?".to_owned(), |b| format!("{b:.0}")),
        c.rss_total_mib,
        c.pss_total_mib,
        agents_mem.rss_mean_mib,
        agents_mem.pss_mean_mib,
        if c.identical_to_sim { "byte-identical to stmr sim" } else { "DIFFERS from stmr sim" },
    )
}
