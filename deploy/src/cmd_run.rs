//! `stmr sim`, `stmr up` and `stmr sweep`: their arguments, one library call each, and what
//! they say.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use stmr_config::cli::ScenarioArgs;
use stmr_monitor::report::ReportOptions;
use stmr_run::simulate::{abandon_if_unrecorded, claim_run_dir, simulate_to_dir};
use stmr_run::up::{Topology, UpOptions, up};
use stmr_rundir::Summary;
use stmr_rundir::output::OutputError;

use crate::out;
use crate::show::{print_table, progress_bar};

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// The scenario [default: `default`], its overrides and seed.
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    size: SizeArgs,
    /// Run directory [default: runs/<scenario>-<seed>/, or the first free runs/<scenario>-<seed>-run<k>/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the run directory at --out if it holds an earlier run: only a run directory's own
    /// files are removed, a directory holding anything else is refused, and neither `.`, its
    /// parents, the home directory nor `/` is ever cleared. (A start that recorded no tick is
    /// replaced without --force.)
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Do not write the report (report.md and plots) into the run directory.
    #[arg(long)]
    no_report: bool,
    /// Threads the agents of a tick are decided on [default: one per core]. The run is the
    /// same whatever the number; swarms under 64 agents use one.
    #[arg(long, default_value_t = 0, hide_default_value = true)]
    threads: usize,
}

#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// The scenario of every run, and its fixed overrides (`--set`; `--seeds` gives the seeds).
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// One axis of the grid: KEY=a,b,c (a list), KEY=FROM:TO:COUNT (linear), or
    /// KEY=log:FROM:TO:COUNT; any key `--set` takes. Repeat for more axes (the first varies slowest).
    #[arg(long = "grid", value_name = "KEY=VALUES", required = true)]
    grid: Vec<String>,
    /// Seeds of every grid point: `1-10`, `1,4,9` or one.
    #[arg(long, default_value = "1-10")]
    seeds: String,
    /// Runs at once [default: one per core].
    #[arg(long)]
    jobs: Option<usize>,
    /// Simulated duration of every run (s), instead of the scenario's.
    #[arg(long, value_parser = positive_seconds)]
    seconds: Option<f64>,
    /// Output directory: `runs.csv`, `runs.json`, `points.csv`, `plots/`, `summary.md`.
    #[arg(long)]
    out: PathBuf,
    /// Keep every run's directory (`OUT/runs/p<point>-s<seed>/`, as `stmr sim` writes it).
    #[arg(long)]
    keep_runs: bool,
    /// Distance (m) within which two agents are in one fragment.
    #[arg(long, default_value_t = 1.0)]
    proximity: f64,
    /// Start afresh in an OUT that holds another sweep (the same sweep is resumed): only a
    /// sweep's own files are removed, and a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, clap::Args)]
pub struct UpArgs {
    /// The scenario [default: `default`], its overrides and seed.
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    size: SizeArgs,
    /// Real-time world instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Run directory [default: runs/<scenario>-<seed>/, or the first free runs/<scenario>-<seed>-run<k>/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the run directory at --out if it holds an earlier run: only a run directory's own
    /// files are removed, a directory holding anything else is refused, and neither `.`, its
    /// parents, the home directory nor `/` is ever cleared. (A start that recorded no tick is
    /// replaced without --force.)
    #[arg(long)]
    force: bool,
    /// Swarm name (several swarms can share a router).
    #[arg(long, default_value = "default")]
    swarm: String,
    /// Router port on 127.0.0.1 [default: a free one].
    #[arg(long, conflicts_with = "connect")]
    port: Option<u16>,
    /// Use an existing router (e.g. `stmr router`) instead of embedding one.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Option<String>,
    /// How long to wait for the router of --connect before giving up (s).
    #[arg(long, value_name = "SECONDS", default_value_t = stmr_net::DEFAULT_CONNECT_TIMEOUT, requires = "connect")]
    connect_timeout: f64,
    /// Which process hosts the router: the world (one hop from each agent to the world, the
    /// fastest) or the launcher (two hops, every process a client).
    #[arg(long, value_enum, default_value = "world", conflicts_with = "connect")]
    router: Topology,
    /// Mutual TLS on loopback with a throwaway CA and one certificate per process, and the key
    /// table's access control (only the world puts frames, agent k only cmd/k): no process
    /// without the run's credentials can join. The credentials are removed when the run ends.
    #[arg(long, conflicts_with = "connect")]
    secure: bool,
    /// The router's limit per client link on `frame` and on `cmd/*`, in messages a second
    /// (0: none): a client flooding those keys gets only this many through. A lockstep tick is
    /// a round trip, far slower than this; a command lost anyway is asked for again.
    #[arg(long, value_name = "HZ", default_value_t = stmr_net::LINK_LIMIT_HZ, conflicts_with = "connect")]
    link_limit: f64,
    /// Start no monitor process.
    #[arg(long)]
    no_monitor: bool,
    /// In real time on a terminal, show a progress bar instead of the monitor's dashboard.
    #[arg(long)]
    no_dashboard: bool,
    /// Serve the live view to a browser on this port (the monitor's `--web`): open
    /// http://127.0.0.1:PORT/ while the run goes. It works offline.
    #[arg(long, value_name = "PORT", conflicts_with = "no_monitor")]
    web: Option<u16>,
    /// Lockstep: how long the world waits for a tick's commands before declaring an agent lost (ms).
    #[arg(long)]
    deadline_ms: Option<u64>,
    /// Do not write the report (report.md and plots) into the run directory.
    #[arg(long)]
    no_report: bool,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// `--agents` and `--seconds`, as `stmr sim` and `stmr up` take them.
#[derive(Debug, clap::Args)]
pub struct SizeArgs {
    /// Number of agents (overrides the scenario's).
    #[arg(long, allow_negative_numbers = true, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    agents: Option<u32>,
    /// Simulated duration in seconds (overrides the scenario's).
    #[arg(long, allow_negative_numbers = true, value_parser = positive_seconds)]
    seconds: Option<f64>,
}

impl SizeArgs {
    /// The overrides they stand for, applied after `--set`.
    fn overrides(&self) -> Vec<String> {
        let mut after = Vec::new();
        if let Some(n) = self.agents {
            after.push(format!("agents={n}"));
        }
        if let Some(t) = self.seconds {
            after.push(format!("duration={t:?}"));
        }
        after
    }
}

/// A `--seconds` value: a finite number of seconds > 0.
pub fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 => Ok(t),
        Ok(t) => Err(format!("must be a finite number of seconds > 0, got {t}")),
        Err(e) => Err(format!("{s:?} is not a number of seconds: {e}")),
    }
}

/// An `--out` that cannot be used, said as the option it came from.
fn out_error(e: OutputError) -> anyhow::Error {
    match e {
        OutputError::Refused { .. } => e.into(),
        e => anyhow::anyhow!("--out {e}"),
    }
}

/// Let go of a start that recorded nothing (a warning if that fails: the run's error matters more).
fn abandon(claimed: stmr_rundir::output::Claimed) {
    let dir = claimed.dir.clone();
    if let Err(e) = abandon_if_unrecorded(claimed) {
        eprintln!("warning: cleaning up {}: {e}", dir.display());
    }
}

/// The report of a run, into its `report/`; a failure is a warning (the run itself is done).
fn write_report(dir: &Path, json: bool) {
    let opts = ReportOptions { run_dir: dir.to_owned(), out: None, agent: 0, weights: None, force: false };
    match stmr_monitor::report::report(&opts) {
        Ok(r) if !json => out!("report in {}/report.md", r.out.display()),
        Ok(_) => {}
        Err(e) => eprintln!("warning: no report: {e}"),
    }
}

/// Say what the scenario does that the paper's guarantees do not cover (it runs anyway).
fn caution(scenario: &stmr_config::Scenario) {
    for c in scenario.cautions() {
        eprintln!("note: {c}");
    }
}

pub fn sim(args: &SimArgs) -> anyhow::Result<()> {
    let scenario = args.scenario.load(&args.size.overrides())?;
    caution(&scenario);
    let claimed = claim_run_dir(args.out.as_deref(), &scenario, args.force).map_err(out_error)?;
    let dir = claimed.dir.clone();
    let bar = progress_bar(scenario.ticks(), format!("{} seed {}", scenario.name, scenario.seed));
    let summary = simulate_to_dir(&scenario, &dir, args.threads, |tick| {
        if tick % 20 == 0 {
            bar.set_position(tick);
        }
    });
    bar.finish_and_clear();
    let summary = match summary {
        Ok(s) => s,
        Err(e) => {
            abandon(claimed);
            return Err(anyhow::Error::from(e).context(format!("running {}", scenario.name)));
        }
    };
    if args.json {
        out!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary, &dir);
    }
    if !args.no_report {
        write_report(&dir, args.json);
    }
    Ok(())
}

pub async fn up_cmd(args: UpArgs) -> anyhow::Result<()> {
    let scenario = args.scenario.load(&args.size.overrides())?;
    caution(&scenario);
    let claimed = claim_run_dir(args.out.as_deref(), &scenario, args.force).map_err(out_error)?;
    let out = claimed.dir.clone();
    let exe = std::env::current_exe().context("locating the stmr binary")?;
    let bin_dir = exe.parent().map(PathBuf::from).unwrap_or_default();
    // In real time on a terminal the monitor's dashboard takes the terminal (`q` closes it; the
    // run goes on); otherwise a progress bar.
    let dashboard = args.realtime
        && !args.no_monitor
        && !args.no_dashboard
        && !args.json
        && std::io::stdout().is_terminal()
        && std::io::stderr().is_terminal();
    let bar = if dashboard {
        indicatif::ProgressBar::hidden()
    } else {
        progress_bar(
            scenario.ticks(),
            format!("{} seed {}: {} agent processes", scenario.name, scenario.seed, scenario.agents),
        )
    };
    let opts = UpOptions {
        scenario,
        out: out.clone(),
        realtime: args.realtime,
        swarm: args.swarm.clone(),
        port: args.port,
        connect: args.connect.clone(),
        connect_timeout: args.connect_timeout,
        topology: args.router,
        bin_dir,
        no_monitor: args.no_monitor,
        dashboard,
        web: args.web,
        deadline_ms: args.deadline_ms,
        announce: true,
        secure: args.secure,
        link_limit: args.link_limit,
    };
    if dashboard {
        crate::show::hold_logs();
    }
    let outcome = up(&opts, stmr_net::shutdown_signal(false), |tick, _| bar.set_position(tick)).await;
    bar.finish_and_clear();
    crate::show::release_logs();
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            abandon(claimed);
            return Err(e.into());
        }
    };
    let recorded = claimed.recorded();
    abandon(claimed);
    let summary = Summary::read(&outcome.summary).ok();
    if let Some(summary) = &summary {
        if args.json {
            out!("{}", serde_json::to_string_pretty(summary)?);
        } else {
            print_table(summary, &out);
        }
    }
    if !args.no_report && outcome.summary.is_file() {
        write_report(&out, args.json);
    }
    if let Some(rt) = summary.as_ref().and_then(|s| s.runtime.as_ref()) {
        if let Some(line) = stmr_world::runtime::rejected_line(&rt.drops) {
            eprintln!("warning: {line} (by process and reason: summary.json, runtime.drops)");
        }
        // An interrupt is said once, below; what else went wrong is the run's.
        let other: Vec<&String> = rt.problems.iter().filter(|p| !p.starts_with("interrupted")).collect();
        if !other.is_empty() {
            eprintln!("run degraded: {}", other.iter().map(|p| p.as_str()).collect::<Vec<_>>().join("; "));
        }
    }
    if outcome.interrupted {
        match &summary {
            Some(s) => eprintln!(
                "interrupted: ticks 0–{} are recorded in {} (summary.json{}); `stmr-monitor report {}` reports on them",
                s.ticks,
                out.display(),
                if args.no_report { "" } else { ", report/" },
                out.display()
            ),
            None if recorded => {
                eprintln!("interrupted: no summary was written; {}/run.log holds what ran", out.display())
            }
            None => eprintln!("interrupted before the run started: nothing was recorded"),
        }
    }
    if outcome.failed.is_empty() {
        if outcome.interrupted {
            // 128 + SIGINT, as a shell reports an interrupted command (and `stmr sweep` exits).
            std::process::exit(130);
        }
        return Ok(());
    }
    let list: Vec<String> = outcome.failed.iter().take(3).map(|(n, s)| format!("{n}: {s}")).collect();
    let more = outcome.failed.len().saturating_sub(3);
    let more = if more > 0 { format!("\n… and {more} more (see {}/logs/)", out.display()) } else { String::new() };
    anyhow::bail!("{} process(es) failed:\n{}{more}", outcome.failed.len(), list.join("\n"))
}

pub fn sweep_cmd(args: &SweepArgs) -> anyhow::Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use stmr_run::sweep::{SweepSpec, parse_axis, parse_seeds};
    use stmr_run::sweep_run::{SweepOutcome, SweepRequest};

    let Some(scenario) = args.scenario.name() else {
        anyhow::bail!(
            "which scenario? give a scenario file or the name of a built-in one ({})",
            stmr_config::builtin::names()
        );
    };
    anyhow::ensure!(args.scenario.seed.is_none(), "--seed: a sweep's seeds are --seeds");
    let grid = args.grid.iter().map(|g| parse_axis(g)).collect::<Result<Vec<_>, _>>()?;
    for (i, a) in grid.iter().enumerate() {
        if grid[..i].iter().any(|b| b.key == a.key) {
            anyhow::bail!("--grid {}: the key is given by two --grid", a.key);
        }
        if args.scenario.set.iter().any(|s| s.split_once('=').is_some_and(|(k, _)| k.trim() == a.key)) {
            anyhow::bail!("--grid {}: the key is also fixed by --set", a.key);
        }
    }
    anyhow::ensure!(args.proximity.is_finite() && args.proximity > 0.0, "--proximity must be > 0 m");
    let spec = SweepSpec {
        scenario: scenario.to_owned(),
        set: args.scenario.set.clone(),
        grid,
        seeds: parse_seeds(&args.seeds)?,
        seconds: args.seconds,
        proximity: args.proximity,
    };
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get))
        .clamp(1, 256);
    let req = SweepRequest { spec, out: args.out.clone(), keep_runs: args.keep_runs, jobs, force: args.force };
    let interrupted = std::sync::Arc::new(AtomicBool::new(false));
    {
        let flag = std::sync::Arc::clone(&interrupted);
        // Ctrl-C or SIGTERM: no new runs; the ones in progress finish and are kept.
        let _ = std::thread::Builder::new().name("signals".into()).spawn(move || {
            if let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() {
                rt.block_on(stmr_net::shutdown_signal(false));
                flag.store(true, Ordering::Relaxed);
            }
        });
    }
    let bar = std::sync::OnceLock::new();
    let outcome = stmr_run::sweep_run::run(
        &req,
        &interrupted,
        |done, todo| {
            if done > 0 {
                eprintln!("resuming: {done} of {} runs already done", done + todo);
            }
            let b = crate::show::runs_bar(
                todo as u64,
                format!("sweep {} ({todo} runs, {jobs} at once)", req.spec.scenario),
            );
            let _ = bar.set(b);
        },
        || {
            if let Some(b) = bar.get() {
                b.inc(1);
            }
        },
    );
    if let Some(b) = bar.get() {
        b.finish_and_clear();
    }
    match outcome? {
        SweepOutcome::Done { runs, points, run_seconds } => {
            out!(
                "{runs} runs ({points} points × {} seeds, {run_seconds:.1} s of runs on {jobs} threads); wrote {}/{{summary.md,runs.csv,runs.json,points.csv,plots/}}",
                req.spec.seeds.len(),
                args.out.display()
            );
            Ok(())
        }
        SweepOutcome::Interrupted { done, total, log } => {
            eprintln!(
                "interrupted: {done} of {total} runs done, kept in {}; run the same command again to resume",
                log.display()
            );
            std::process::exit(130);
        }
    }
}
