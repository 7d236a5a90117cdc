//! `stmr paper`, `stmr bench` (and its hidden `floor` helper): their arguments, one library
//! call each, and what they say.

use std::path::{Path, PathBuf};

use anyhow::Context;
use stmr_lab::scale;
use stmr_run::up::Topology;
use stmr_rundir::output;

use crate::out;

#[derive(Debug, clap::Args)]
pub struct PaperArgs {
    /// Output directory: paper.md, claims.md, claims.json, figures/, runs/. An earlier one is not
    /// replaced without --force.
    #[arg(long, default_value = "paper")]
    out: PathBuf,
    /// Replace what an earlier `stmr paper` left in --out: only its own files are removed, and
    /// a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// Fewer seeds and trials, shorter runs (what the test suite runs).
    #[arg(long)]
    quick: bool,
    /// Print the claims table as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Scenario the runs are made of (agents and duration are set per run).
    #[arg(long, default_value = "default")]
    scenario: String,
    /// Agent counts for the lockstep runs.
    #[arg(long, value_delimiter = ',', default_value = "1,20,50,100")]
    lockstep: Vec<u32>,
    /// Agent counts for the real-time runs.
    #[arg(long, value_delimiter = ',', default_value = "20,50,100,200")]
    realtime: Vec<u32>,
    /// Simulated seconds per run [default: 20; 5 with --scale and --processes].
    #[arg(long)]
    seconds: Option<f64>,
    /// Which process hosts the router of the runs (as `stmr up --router`).
    #[arg(long, value_enum, default_value = "world")]
    router: Topology,
    /// Run every case secured, as `stmr up --secure` (to measure what TLS and access control cost).
    #[arg(long)]
    secure: bool,
    /// TCP port on 127.0.0.1 of the routers of the floor and of every run (one after another)
    /// [default: a free one each time].
    #[arg(long)]
    port: Option<u16>,
    /// Directory of the runs and the report [default: runs/bench/, or the first free
    /// runs/bench-run<k>/]. An earlier bench there is not replaced without --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace an earlier bench in --out: only a bench's own files are removed, and a directory
    /// holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// Print the report as JSON (the table goes to stderr).
    #[arg(long)]
    json: bool,
    /// Instead of the table: one real-time run of `--soak-agents` agents for this many minutes,
    /// reporting missed ticks, drops and every process's resident memory near its start and end
    /// (`OUT/soak.json`).
    #[arg(long, value_name = "MINUTES", value_parser = positive_minutes)]
    soak: Option<f64>,
    /// Agents of the soak run.
    #[arg(long, default_value_t = 50, requires = "soak")]
    soak_agents: u32,
    /// Instead of the table: how one process's simulation (`stmr sim`'s work) grows with N, at
    /// the scenario's density, for each of `--scale-models` and `--scale-agents`, each case in a
    /// process of its own (`OUT/scale.{json,csv,png,svg}`). `--seconds` defaults to 5 here.
    #[arg(long, conflicts_with = "soak")]
    scale: bool,
    /// Agent counts of `--scale`.
    #[arg(long, value_delimiter = ',', default_value = "20,50,100,300,1000,3000,10000", requires = "scale")]
    scale_agents: Vec<u32>,
    /// Render models of `--scale`.
    #[arg(long, value_delimiter = ',', default_value = "disc,point", value_parser = ["disc", "point"], requires = "scale")]
    scale_models: Vec<String>,
    /// Threads of each `--scale` case [default: one per core].
    #[arg(long, default_value_t = 0, hide_default_value = true)]
    threads: usize,
    /// Instead of the table: lockstep swarms of this many agent processes (e.g. `20,100,1000`) at
    /// the scenario's density with a vision range (`--processes-range`), each with whole and
    /// near frames (`--processes-frames`): start-up, speed, CPU and TCP bytes received per
    /// agent-tick, memory of every process (`OUT/processes.json`). No monitor. `--seconds`
    /// defaults to 5 here.
    #[arg(long, value_delimiter = ',', conflicts_with_all = ["soak", "scale"])]
    processes: Vec<u32>,
    /// Frames of `--processes`: `full`, `near`, or both.
    #[arg(long, value_delimiter = ',', default_value = "full,near", value_parser = ["full", "near"])]
    processes_frames: Vec<String>,
    /// Vision range of `--processes` (m): at the default scenario's density (2.2 agents/m²),
    /// 2 m holds some 28 neighbours.
    #[arg(long, default_value_t = 2.0)]
    processes_range: f64,
    /// One case of `--scale`, MODEL:N, run in this process (how the parent starts each case).
    #[arg(long, hide = true)]
    scale_case: Option<String>,
}

fn positive_minutes(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(m) if m.is_finite() && m > 0.0 && m <= 7.0 * 24.0 * 60.0 => Ok(m),
        _ => Err(format!("{s:?} is not a number of minutes in (0, 10080]")),
    }
}

#[derive(Debug, clap::Args)]
pub struct FloorArgs {
    #[command(flatten)]
    zenoh: stmr_net::ZenohArgs,
    /// `echo` answers pings until its stdin closes; `ping` prints its round-trip times (ms) as JSON.
    #[arg(long, value_parser = ["echo", "ping"])]
    role: String,
    /// Round trips to measure.
    #[arg(long, default_value_t = 2000)]
    count: u64,
    /// Milliseconds from one round trip's start to the next (0: back to back).
    #[arg(long, default_value_t = 0)]
    gap_ms: u64,
    /// Stop when stdin closes (set by `stmr bench`).
    #[arg(long)]
    parent_watch: bool,
}

/// `stmr bench`: one case of `--scale` (a child), the `--scale` table, or the runtime bench.
pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    if args.scale_case.is_some() {
        return scale_case(&args);
    }
    let out = bench_dir(&args)?;
    if args.scale {
        return scale_cmd(&args, &out);
    }
    // The floor's router is this process's: give it the world's Zenoh runtimes, so the floor
    // is measured against the router configuration of the runs.
    stmr_net::with_zenoh_runtime(stmr_net::SINGLE_THREAD_RUNTIME);
    crate::tokio_main(bench_cmd(args, out))
}

/// The directory of a bench: `--out` under the overwrite rule, else the first free
/// `runs/bench[-run<k>]/`.
fn bench_dir(args: &BenchArgs) -> anyhow::Result<PathBuf> {
    if let Some(dir) = &args.out {
        return Ok(output::claim(dir, output::Layout::bench(), args.force)
            .map_err(|e| anyhow::anyhow!("--out {e}"))?
            .dir);
    }
    let base = PathBuf::from("runs/bench");
    output::numbered(&base)
        .find_map(|p| output::claim(&p, output::Layout::bench(), false).ok())
        .map(|c| c.dir)
        .ok_or_else(|| anyhow::anyhow!("no free bench directory next to {}", base.display()))
}

/// One case of `stmr bench --scale`, in the directory its parent claimed.
fn scale_case(args: &BenchArgs) -> anyhow::Result<()> {
    let parent = args.out.as_deref().context("--scale-case needs --out")?;
    let spec = args.scale_case.as_deref().context("--scale-case MODEL:N")?;
    let (model, n) = spec.split_once(':').context("--scale-case is MODEL:N")?;
    let n: u32 = n.parse().context("--scale-case N")?;
    let scenario = scale::case_scenario(&args.scenario, model, n, args.seconds.unwrap_or(5.0))?;
    let case = scale::run_case_in(parent, &scenario, args.threads)?;
    out!("{}", serde_json::to_string(&case)?);
    Ok(())
}

/// `stmr bench --scale`: each case in a child process, then the table, the fit and the plot.
fn scale_cmd(args: &BenchArgs, out: &Path) -> anyhow::Result<()> {
    let req = scale::ScaleRequest {
        exe: std::env::current_exe().context("locating the stmr binary")?,
        scenario: args.scenario.clone(),
        out: out.to_owned(),
        seconds: args.seconds.unwrap_or(5.0),
        threads: args.threads,
        models: args.scale_models.clone(),
        agents: args.scale_agents.clone(),
    };
    let head = ["model", "N", "threads", "ms/tick", "× real", "CPU s", "record ms", "peak MiB"];
    out!(
        "{:<6} {:>6} {:>8} {:>9} {:>9} {:>9} {:>11} {:>9}",
        head[0],
        head[1],
        head[2],
        head[3],
        head[4],
        head[5],
        head[6],
        head[7]
    );
    out!("{:<6} {:>6} {:>8} {:>9} {:>9} {:>9} {:>11} {:>9}", "", "", "", "", "", "", "mean/max", "");
    let (_, fits) = scale::run_all(&req, |case| {
        out!(
            "{:<6} {:>6} {:>8} {:>9.3} {:>9.2} {:>9.2} {:>5.2}/{:<5.1} {:>9.1}",
            case.model,
            case.agents,
            case.threads,
            case.ms_per_tick,
            case.realtime,
            case.cpu_s,
            case.record_ms_mean,
            case.record_ms_max,
            case.peak_mib
        );
    })?;
    for (model, k) in &fits {
        out!("{model}: time per tick grows as N^{k:.2} from N = 100 on");
    }
    out!("machine: {}; wrote {}/scale.{{json,csv,png,svg}}", stmr_lab::bench::machine(), out.display());
    Ok(())
}

pub async fn floor_cmd(args: FloorArgs) -> anyhow::Result<()> {
    use stmr_lab::floor;
    let session = args.zenoh.open(stmr_net::Mode::Client).await?;
    if args.role == "echo" {
        floor::echo(&session, &args.zenoh.swarm, stmr_net::shutdown_signal(args.parent_watch)).await?;
    } else {
        let gap = std::time::Duration::from_millis(args.gap_ms);
        let rtts = floor::ping(&session, &args.zenoh.swarm, args.count, gap, || {}).await?;
        out!("{}", serde_json::to_string(&rtts)?);
    }
    session.close().await.map_err(|e| anyhow::anyhow!("closing the session: {}", stmr_net::reason(&e)))?;
    Ok(())
}
pub fn paper_cmd(args: &PaperArgs) -> anyhow::Result<()> {
    output::claim(&args.out, output::Layout::paper(), args.force)?;
    let quiet = args.json;
    let out = stmr_lab::paper::paper(args.quick, &args.out, |line| {
        if !quiet {
            eprintln!("{line}");
        }
    })
    .with_context(|| format!("regenerating the paper into {}", args.out.display()))?;
    if args.json {
        out!("{}", serde_json::to_string_pretty(&out.table)?);
        return Ok(());
    }
    out!(
        "{:<6} {:<40} measured  ((r): a revised criterion, its verdict kept but not counted; ≈: not distinguishable at 5 %)",
        "",
        "claim"
    );
    for c in &out.table.claims {
        let verdict = match (c.reproduced, c.not_distinguishable, c.revised.is_some()) {
            (true, _, true) => "ok (r)",
            (false, true, true) => "≈ (r)",
            (false, false, true) => "NO (r)",
            (true, _, false) => "ok",
            (false, true, false) => "≈",
            (false, false, false) => "NO",
        };
        out!("{verdict:<6} {:<40} {}", c.id, c.measured);
    }
    out!();
    out!(
        "{} of {} claims reproduced, {} not distinguishable ({} criteria revised to test the paper's sentence as written; under the first criteria: {} of {}); {} runs and {} figures in {:.1} s",
        out.table.reproduced,
        out.table.total,
        out.table.not_distinguishable,
        out.table.claims.iter().filter(|c| c.revised.is_some()).count(),
        out.table.reproduced_first_criteria,
        out.table.total,
        out.runs,
        out.figures.len(),
        out.wall_seconds
    );
    out!("wrote {}/{{paper.md,claims.md,claims.json,figures/,runs/}}", args.out.display());
    Ok(())
}

async fn bench_cmd(args: BenchArgs, out: PathBuf) -> anyhow::Result<()> {
    let scenario = stmr_config::cli::load(Some(&args.scenario), &[], None)?;
    let exe = std::env::current_exe().context("locating the stmr binary")?;
    let opts = stmr_lab::bench::BenchOptions {
        scenario,
        bin_dir: exe.parent().map(PathBuf::from).unwrap_or_default(),
        out: out.clone(),
        lockstep: args.lockstep.clone(),
        realtime: args.realtime.clone(),
        seconds: args.seconds.unwrap_or(if args.processes.is_empty() { 20.0 } else { 5.0 }),
        topology: args.router,
        secure: args.secure,
        port: args.port,
    };
    let json = args.json;
    if !args.processes.is_empty() {
        return processes_cmd(&args, &opts, &out).await;
    }
    if let Some(minutes) = args.soak {
        out!("soak: {} agents in real time for {minutes} min…", args.soak_agents);
        let r = stmr_lab::bench::soak(&opts, args.soak_agents, minutes).await?;
        let text = serde_json::to_string_pretty(&r)?;
        std::fs::write(out.join("soak.json"), format!("{text}\n")).context("writing soak.json")?;
        if json {
            out!("{text}");
            return Ok(());
        }
        out!(
            "soak N = {} for {minutes} min: {} ticks, missed {} of {} agent-ticks, world late {} ticks, p50 {:.2} ms, p99 {:.2} ms, max {:.1} ms, {} drops, {}",
            r.agents,
            r.ticks,
            r.missed_agent_ticks,
            r.agent_ticks,
            r.late_world_ticks,
            r.p50_ms,
            r.p99_ms,
            r.max_ms,
            r.dropped_total,
            if r.healthy { "healthy".to_owned() } else { format!("degraded: {}", r.problems.join("; ")) }
        );
        for (group, (a, b)) in &r.memory {
            out!(
                "  {group:<13} ×{:<3} resident at 5 %: max {:.1} MiB, mean {:.1}; at 95 %: max {:.1} MiB, mean {:.1}",
                b.processes,
                a.rss_max_mib,
                a.rss_mean_mib,
                b.rss_max_mib,
                b.rss_mean_mib
            );
        }
        out!("machine: {} ({} cores); JSON in {}", r.machine, r.cores, out.join("soak.json").display());
        return Ok(());
    }
    let report = stmr_lab::bench::bench(&opts, |line| if json { eprintln!("{line}") } else { out!("{line}") }).await?;
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(out.join("bench.json"), format!("{text}\n")).context("writing bench.json")?;
    if json {
        out!("{text}");
    } else {
        out!("machine: {} ({} cores); JSON in {}", report.machine, report.cores, out.join("bench.json").display());
    }
    Ok(())
}

/// `stmr bench --processes`: each case, a line as it is measured, then `processes.json`.
async fn processes_cmd(args: &BenchArgs, opts: &stmr_lab::bench::BenchOptions, out: &Path) -> anyhow::Result<()> {
    use stmr_config::scenario::Frames;
    use stmr_lab::processes;
    if !(args.processes_range.is_finite() && args.processes_range > 0.0) {
        anyhow::bail!("--processes-range must be a number of metres > 0, got {}", args.processes_range);
    }
    let frames = args.processes_frames.iter().map(|f| if f == "near" { Frames::Near } else { Frames::Full }).collect();
    let req = processes::ProcessRequest { agents: args.processes.clone(), frames, range: args.processes_range };
    let json = args.json;
    out!(
        "lockstep, one process per agent, {} at the scenario's density, range {} m, {} s simulated each, no monitor:",
        opts.scenario.name,
        req.range,
        opts.seconds
    );
    let cases = processes::run(opts, &req, |line| if json { eprintln!("{line}") } else { out!("{line}") }).await?;
    let report = serde_json::json!({
        "machine": stmr_lab::bench::machine(),
        "cores": std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
        "scenario": opts.scenario.name,
        "range_m": req.range,
        "seconds": opts.seconds,
        "cases": cases,
    });
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(out.join("processes.json"), format!("{text}\n")).context("writing processes.json")?;
    if json {
        out!("{text}");
    } else {
        out!("machine: {}; JSON in {}", stmr_lab::bench::machine(), out.join("processes.json").display());
    }
    let differ: Vec<String> =
        cases.iter().filter(|c| !c.identical_to_sim).map(|c| format!("N = {} {} frames", c.agents, c.frames)).collect();
    if !differ.is_empty() {
        anyhow::bail!("these runs differ from stmr sim's of the same scenario: {}", differ.join(", "));
    }
    Ok(())
}
