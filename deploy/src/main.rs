//! `stmr`: run an STMR swarm in one process (`stmr sim`) or as one process per agent over
//! Zenoh (`stmr up`), or host a router for agents on other machines (`stmr router`).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use stmr_config::cli as scenarios;
use stmr_run::simulate::{default_dir, simulate_to_dir};
use stmr_run::up::{Topology, UpOptions, router, up};
use stmr_rundir::{Summary, output};

/// `println!` that stops quietly when stdout is closed (`stmr scenarios | head`): the command
/// still finishes its work (a run directory, a report), it just has no one to tell.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

#[derive(Debug, Parser)]
#[command(name = "stmr", version, about = "Small-target motion reactive (STMR) robot swarm")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole swarm in this process and write a run directory.
    Sim(SimArgs),
    /// Run the swarm as separate processes over Zenoh: router, world, monitor, N agents.
    Up(UpArgs),
    /// Run one scenario over a grid of parameter values and seeds, in process on all cores, and
    /// summarise every run and every grid point (resumable: rerun the same command).
    Sweep(SweepArgs),
    /// Host a Zenoh router for agents, worlds and monitors on other machines.
    Router(RouterArgs),
    /// Measure the distributed runtime with real processes (build with --release first).
    Bench(BenchArgs),
    /// One side of the Zenoh floor measurement of `stmr bench` (a ping-pong through a router).
    #[command(hide = true)]
    Floor(FloorArgs),
    /// Regenerate the paper's figures and test its claims (every set-up of its experiments, in process).
    Paper(PaperArgs),
    /// List the built-in scenarios.
    Scenarios,
    /// Write man pages and shell completions of stmr, stmr-agent, stmr-world and stmr-monitor
    /// (each binary also answers `--man-page` and `--completions SHELL` itself).
    Docs(DocsArgs),
    /// Real robots: render the deployment files of a fleet.
    #[command(subcommand)]
    Deploy(DeployCommand),
}

#[derive(Debug, clap::Args)]
struct DocsArgs {
    /// Output directory: `man/NAME.1` (and `man/NAME-SUBCOMMAND.1`) and
    /// `completions/{bash,zsh,fish}/…` are written there. Earlier ones are not replaced without
    /// --force.
    #[arg(long, default_value = "docs-out")]
    out: PathBuf,
    /// Replace what an earlier `stmr docs` left in --out: only its own files are removed, and
    /// a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Subcommand)]
enum DeployCommand {
    /// Write, from a fleet file, every robot's agent config, systemd unit, Zenoh client config and
    /// zenoh-bridge-ros2dds config, and the base station's router and relay configs and units.
    Render(RenderArgs),
    /// One installable archive per robot (agent binary, configs, TLS material, units and an
    /// install.sh that checks its manifest) and one for the base station.
    Bundle(BundleArgs),
}

#[derive(Debug, clap::Args)]
struct BundleArgs {
    /// Fleet file (TOML).
    fleet: PathBuf,
    /// Output directory: robot-<id>.tar.gz, base.tar.gz (and their unpacked trees); the site CA
    /// in OUT/ca/ (made, or reused from there; its key never goes into a bundle).
    #[arg(long)]
    out: PathBuf,
    /// Replace what an earlier bundle left in --out: only its own files are removed (never the site CA), and
    /// a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// The robots' target, e.g. aarch64-unknown-linux-gnu (a Raspberry Pi's Ubuntu arm64): the
    /// agent is taken from target/<TARGET>/release/stmr-agent unless --agent names it.
    #[arg(long, value_name = "TRIPLE")]
    target: Option<String>,
    /// The agent binary to bundle [default: from --target, else the stmr-agent next to this binary].
    #[arg(long, value_name = "FILE")]
    agent: Option<PathBuf>,
    /// Where the base station's stmr, stmr-world and stmr-monitor are [default: next to this binary].
    #[arg(long, value_name = "DIR")]
    base_bin_dir: Option<PathBuf>,
    #[command(flatten)]
    site: SiteArgs,
}

#[derive(Debug, clap::Args)]
struct RenderArgs {
    /// Fleet file (TOML), e.g. deploy/fleets/turtlebot-5.toml.
    fleet: PathBuf,
    /// Output directory (created). An earlier render there is not replaced without --force;
    /// its site CA (OUT/ca/) is always kept and reused.
    #[arg(long)]
    out: PathBuf,
    /// Replace what an earlier render left in --out: only its own files are removed (never the site CA), and
    /// a directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// A secured deployment, the default: TLS with a certificate per process, signed by a site
    /// CA (made in OUT/ca/, or reused from there), and deny-by-default access control on the
    /// router. Kept for scripts that name it.
    #[arg(long, hide = true, conflicts_with = "insecure")]
    tls: bool,
    #[command(flatten)]
    site: SiteArgs,
}

/// How a deployment (`render`, `bundle`) is secured.
#[derive(Debug, clap::Args)]
struct SiteArgs {
    /// An open deployment: plain TCP and no access control. Anyone who can reach the router can
    /// then drive every robot (publish its commands or its `cmd_vel`), forge the world's frames
    /// and read everything. For an isolated bench network only.
    #[arg(long)]
    insecure: bool,
    /// Another name or address of the router in its certificate (besides the fleet's router host),
    /// e.g. `--tls-san localhost --tls-san 127.0.0.1`.
    #[arg(long, value_name = "NAME", conflicts_with = "insecure")]
    tls_san: Vec<String>,
    /// Validity of the process certificates, in days (a new CA gets ten times this).
    #[arg(long, value_name = "DAYS", default_value_t = 365, conflicts_with = "insecure", value_parser = clap::value_parser!(u32).range(1..=36500))]
    tls_days: u32,
}

impl SiteArgs {
    /// The site's credentials (the CA of `out/ca/` reused, or a new one), or `None` for an open
    /// deployment, after saying what that allows.
    fn credentials(
        &self,
        out: &Path,
        fleet: &stmr_config::fleet::Fleet,
    ) -> anyhow::Result<Option<stmr_site::render::Tls>> {
        if self.insecure {
            eprintln!(
                "warning: an open deployment (--insecure): plain TCP, no access control. Anyone who can reach {} can \
                 drive every robot, forge the world's frames and read everything.",
                fleet.router
            );
            return Ok(None);
        }
        Ok(Some(site_credentials(out, &self.tls_san, self.tls_days, fleet)?))
    }
}

#[derive(Debug, clap::Args)]
struct PaperArgs {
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
struct SimArgs {
    /// Scenario file, or the name of a built-in scenario (`stmr scenarios`); default: `default`.
    scenario: Option<String>,
    /// Seed of the initial conditions (overrides the file's).
    #[arg(long)]
    seed: Option<u64>,
    /// Run directory [default: runs/<scenario>-<seed>/, or the first free runs/<scenario>-<seed>-run<k>/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the run directory at --out if it holds an earlier run: only a run directory's own
    /// files are removed, a directory holding anything else is refused, and neither `.`, its
    /// parents, the home directory nor `/` is ever cleared. (A start that recorded no tick is
    /// replaced without --force.)
    #[arg(long)]
    force: bool,
    /// Override a scenario value, e.g. `--set agents=50 --set render.model=point`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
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
struct SweepArgs {
    /// Scenario file, or the name of a built-in scenario.
    scenario: String,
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
    /// Fixed overrides of every run (KEY=VALUE).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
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
struct UpArgs {
    /// Scenario file, or the name of a built-in scenario; default: `default`.
    scenario: Option<String>,
    /// Number of agents (overrides the scenario's).
    #[arg(long)]
    agents: Option<u32>,
    /// Seed of the initial conditions.
    #[arg(long)]
    seed: Option<u64>,
    /// Simulated duration in seconds (overrides the scenario's).
    #[arg(long, value_parser = positive_seconds)]
    seconds: Option<f64>,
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
    /// Override a scenario value (KEY=VALUE).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Swarm name (several swarms can share a router).
    #[arg(long, default_value = "default")]
    swarm: String,
    /// Router port on 127.0.0.1 [default: a free one].
    #[arg(long, conflicts_with = "connect")]
    port: Option<u16>,
    /// Use an existing router (e.g. `stmr router`) instead of embedding one.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Option<String>,
    /// Which process hosts the router: the world (one hop from each agent to the world, the
    /// fastest) or the launcher (two hops, every process a client).
    #[arg(long, value_enum, default_value = "world", conflicts_with = "connect")]
    router: Topology,
    /// Start no monitor process.
    #[arg(long)]
    no_monitor: bool,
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

#[derive(Debug, clap::Args)]
struct BenchArgs {
    /// Scenario the runs are made of (agents and duration are set per run).
    #[arg(long, default_value = "default")]
    scenario: String,
    /// Agent counts for the lockstep runs.
    #[arg(long, value_delimiter = ',', default_value = "1,20,50,100")]
    lockstep: Vec<u32>,
    /// Agent counts for the real-time runs.
    #[arg(long, value_delimiter = ',', default_value = "20,50,100,200")]
    realtime: Vec<u32>,
    /// Simulated seconds per run [default: 20; 5 with --scale].
    #[arg(long)]
    seconds: Option<f64>,
    /// Which process hosts the router of the runs (as `stmr up --router`).
    #[arg(long, value_enum, default_value = "world")]
    router: Topology,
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
struct FloorArgs {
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

#[derive(Debug, clap::Args)]
struct RouterArgs {
    /// Endpoint(s) to listen on [default: the config file's, or tcp/0.0.0.0:7447].
    #[arg(long)]
    listen: Vec<String>,
    /// A Zenoh JSON5 configuration file, applied first (TLS, access control; e.g. the
    /// `base/zenoh-router.json5` of `stmr deploy render`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    if let Some(code) = stmr_net::docs::generate::<Cli>() {
        return code;
    }
    stmr_net::init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => sim(&args),
        Command::Sweep(args) => sweep_cmd(&args),
        Command::Docs(args) => docs(&args),
        Command::Up(args) => tokio_main(up_cmd(args)),
        Command::Router(args) => tokio_main(async {
            Ok(router(&args.listen, args.config.as_deref(), stmr_net::shutdown_signal(false)).await?)
        }),
        Command::Bench(args) if args.scale_case.is_some() => scale_case(&args),
        Command::Bench(args) if args.scale => bench_dir(&args).and_then(|out| scale_cmd(&args, &out)),
        Command::Bench(args) => {
            // The floor's router is this process's: give it the world's Zenoh runtimes, so the
            // floor is measured against the router configuration of the runs.
            stmr_net::with_zenoh_runtime(stmr_net::SINGLE_THREAD_RUNTIME);
            bench_dir(&args).and_then(|out| tokio_main(bench_cmd(args, out)))
        }
        Command::Floor(args) => {
            // A client like an agent, with an agent's Zenoh runtimes.
            stmr_net::with_zenoh_runtime(stmr_net::SINGLE_THREAD_RUNTIME);
            tokio_main(floor_cmd(args))
        }
        Command::Paper(args) => paper_cmd(&args),
        Command::Deploy(DeployCommand::Render(args)) => render(&args),
        Command::Deploy(DeployCommand::Bundle(args)) => bundle(&args),
        Command::Scenarios => {
            for (name, text) in stmr_config::builtin::BUILTIN {
                let description =
                    stmr_config::Scenario::from_toml_str(text, name).map(|s| s.description).unwrap_or_default();
                out!("{name:<22} {description}");
            }
            Ok(())
        }
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// The four binaries' man pages and completions, each asked of the binary itself (installed
/// next to this one).
fn docs(args: &DocsArgs) -> anyhow::Result<()> {
    let me = std::env::current_exe().context("finding this executable")?;
    let dir = me.parent().context("the directory of this executable")?;
    // Where each shell looks for them: bash-completion's name, zsh's `_name`, fish's `name.fish`.
    let shells = [("bash", "", ""), ("zsh", "_", ""), ("fish", "", ".fish")];
    output::claim(&args.out, output::Layout::docs(), args.force)?;
    let mut written = 0;
    for name in ["stmr", "stmr-agent", "stmr-world", "stmr-monitor"] {
        let bin = dir.join(name);
        let run = |args: &[&str]| -> anyhow::Result<Vec<u8>> {
            let o = std::process::Command::new(&bin)
                .args(args)
                .output()
                .with_context(|| format!("running {} (build every binary first: cargo build)", bin.display()))?;
            anyhow::ensure!(
                o.status.success(),
                "{} {}: {}",
                bin.display(),
                args.join(" "),
                String::from_utf8_lossy(&o.stderr)
            );
            Ok(o.stdout)
        };
        let write = |path: PathBuf, bytes: Vec<u8>| -> anyhow::Result<()> {
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
            }
            std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))
        };
        let man = args.out.join("man");
        std::fs::create_dir_all(&man).with_context(|| format!("creating {}", man.display()))?;
        let man = man.to_str().context("a UTF-8 output directory")?;
        run(&["--man-page", man])?;
        for (shell, prefix, suffix) in shells {
            let path = args.out.join("completions").join(shell).join(format!("{prefix}{name}{suffix}"));
            write(path, run(&["--completions", shell])?)?;
        }
        written += 3;
    }
    println!(
        "wrote {written} completion scripts to {0}/completions/<shell>/ and the man pages to {0}/man/ (`man -l {0}/man/stmr.1`)",
        args.out.display()
    );
    Ok(())
}

fn render(args: &RenderArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.fleet).with_context(|| format!("reading {}", args.fleet.display()))?;
    let fleet = stmr_config::fleet::Fleet::from_toml_str(&text, &args.fleet.display().to_string())?;
    for w in stmr_site::render::warnings(&fleet) {
        eprintln!("stmr deploy render: warning: {}: {w}", args.fleet.display());
    }
    output::claim(&args.out, output::Layout::deployment(), args.force)?;
    let tls = args.site.credentials(&args.out, &fleet)?;
    let files = stmr_site::render::render(&fleet, &text, tls.as_ref())?;
    for f in &files {
        write_rendered(&args.out, f)?;
    }
    // A directory that holds a private key is its owner's only.
    for dir in files.iter().filter(|f| f.private).filter_map(|f| args.out.join(&f.path).parent().map(PathBuf::from)) {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700))
            .with_context(|| format!("chmod {}", dir.display()))?;
    }
    out!(
        "wrote {} files for {} robots into {} (see {}/INSTALL.md)",
        files.len(),
        fleet.robots.len(),
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

/// `stmr deploy bundle`: render in memory, then one bundle per robot and one for the base.
fn bundle(args: &BundleArgs) -> anyhow::Result<()> {
    use stmr_site::bundle;
    let text = std::fs::read_to_string(&args.fleet).with_context(|| format!("reading {}", args.fleet.display()))?;
    let fleet = stmr_config::fleet::Fleet::from_toml_str(&text, &args.fleet.display().to_string())?;
    for w in stmr_site::render::warnings(&fleet) {
        eprintln!("stmr deploy bundle: warning: {}: {w}", args.fleet.display());
    }
    output::claim(&args.out, output::Layout::deployment(), args.force)?;
    let tls = args.site.credentials(&args.out, &fleet)?;
    let rendered = stmr_site::render::render(&fleet, &text, tls.as_ref())?;
    // The site CA stays here, with its key, for the next render or bundle.
    for f in rendered.iter().filter(|f| f.path.starts_with("ca")) {
        write_rendered(&args.out, f)?;
    }
    let here = std::env::current_exe().context("finding this executable")?;
    let here = here.parent().context("the directory of this executable")?.to_path_buf();
    let agent = match (&args.agent, &args.target) {
        (Some(a), _) => a.clone(),
        (None, Some(t)) => PathBuf::from("target").join(t).join("release/stmr-agent"),
        (None, None) => here.join("stmr-agent"),
    };
    let base_bin = args.base_bin_dir.clone().unwrap_or(here);
    let mut archives = Vec::new();
    for r in &fleet.robots {
        let name = format!("robot-{}", r.id);
        let entries = bundle::entries(&rendered, &name, &[("stmr-agent", &agent)])?;
        let mut units = vec!["stmr-agent".to_owned()];
        if r.mapping == stmr_config::fleet::KeyMapping::Ros2dds {
            units.push("zenoh-bridge-ros2dds".to_owned());
        }
        archives.push(bundle::write(&args.out, &name, &entries, &units)?);
    }
    let bins: Vec<(&str, PathBuf)> =
        ["stmr", "stmr-world", "stmr-monitor"].iter().map(|n| (*n, base_bin.join(n))).collect();
    let bins: Vec<(&str, &Path)> = bins.iter().map(|(n, p)| (*n, p.as_path())).collect();
    let entries = bundle::entries(&rendered, "base", &bins)?;
    archives.push(bundle::write(&args.out, "base", &entries, &["stmr-router".to_owned()])?);
    for a in &archives {
        let size = std::fs::metadata(a).map(|m| m.len()).unwrap_or(0);
        out!("{} ({:.1} MiB)", a.display(), size as f64 / 1_048_576.0);
    }
    out!(
        "on each robot: tar xzf robot-<id>.tar.gz && sudo robot-<id>/install.sh (--dry-run first to see what it does); on the base station the same with base.tar.gz"
    );
    Ok(())
}

/// The site CA of `OUT/ca/` when there is one (so that re-rendering keeps every installed
/// certificate valid), a new one otherwise; and fresh certificates for every process.
fn site_credentials(
    out: &Path,
    tls_san: &[String],
    tls_days: u32,
    fleet: &stmr_config::fleet::Fleet,
) -> anyhow::Result<stmr_site::render::Tls> {
    use stmr_site::tls::SiteCa;
    let (cert, key) = (out.join("ca/ca.pem"), out.join("ca/ca-key.pem"));
    let ca = if cert.is_file() && key.is_file() {
        let read = |p: &std::path::Path| std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()));
        let ca = SiteCa::load(&read(&cert)?, &read(&key)?)
            .with_context(|| format!("loading the site CA in {}", cert.display()))?;
        println!("signing with the existing site CA {}", cert.display());
        ca
    } else {
        SiteCa::generate(tls_days.saturating_mul(10))?
    };
    Ok(stmr_site::render::Tls::issue(fleet, ca, tls_san, tls_days)?)
}

/// Write one rendered file under `out`; a private key readable by its owner only.
fn write_rendered(out: &std::path::Path, f: &stmr_site::render::Rendered) -> anyhow::Result<()> {
    use std::io::Write as _;
    use std::os::unix::fs::{OpenOptionsExt as _, PermissionsExt as _};
    let path = out.join(&f.path);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mode = if f.private { 0o600 } else { 0o644 };
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(mode)
        .open(&path)
        .with_context(|| format!("writing {}", path.display()))?;
    // An existing file keeps its old mode on open: set it.
    file.set_permissions(std::fs::Permissions::from_mode(mode)).with_context(|| format!("chmod {}", path.display()))?;
    file.write_all(f.contents.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Write `RUN_DIR/report/` with `stmr-monitor report` (next to this binary).
fn write_report(run_dir: &std::path::Path) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("locating the stmr binary")?;
    let monitor = exe.with_file_name(format!("stmr-monitor{}", std::env::consts::EXE_SUFFIX));
    if !monitor.is_file() {
        anyhow::bail!("no report: {} is not built (`cargo build --release` builds it)", monitor.display());
    }
    let o = std::process::Command::new(&monitor)
        .arg("report")
        .arg(run_dir)
        .output()
        .context("running stmr-monitor report")?;
    if !o.status.success() {
        anyhow::bail!("stmr-monitor report failed: {}", String::from_utf8_lossy(&o.stderr).trim());
    }
    Ok(())
}

fn tokio_main(f: impl std::future::Future<Output = anyhow::Result<()>>) -> anyhow::Result<()> {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?.block_on(f)
}

/// The time left at the mean rate so far, once there is a rate to speak of (half a second and
/// 1 % in): before that, a guess from the first ticks (which include the start-up) would say
/// minutes for a run of seconds.
fn remaining(state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write) {
    let (pos, elapsed) = (state.pos(), state.elapsed().as_secs_f64());
    let len = state.len().unwrap_or(0);
    if pos == 0 || elapsed < 0.5 || pos * 100 < len {
        let _ = w.write_str("eta …");
        return;
    }
    let left = elapsed * (len.saturating_sub(pos)) as f64 / pos as f64;
    let _ = if left < 60.0 {
        write!(w, "eta {left:.0}s")
    } else {
        write!(w, "eta {}m{:02}s", (left / 60.0).floor(), (left % 60.0).floor())
    };
}

fn progress_bar(len: u64, message: String) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:40}] {pos}/{len} ticks ({per_sec}, {remaining})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .with_key("remaining", remaining)
            .progress_chars("=> "),
    );
    bar.set_message(message);
    bar
}

/// The directory a new run writes: `--out` under the overwrite rule of [`output`], else the
/// default `runs/<scenario>-<seed>/` or, when that is taken, the first free
/// `runs/<scenario>-<seed>-run<k>/`. A run never writes over another, nor beside foreign files.
fn run_dir(out: Option<&Path>, scenario: &stmr_config::Scenario, force: bool) -> anyhow::Result<output::Claimed> {
    if let Some(dir) = out {
        return output::claim(dir, output::Layout::run(), force).map_err(out_error);
    }
    let base = default_dir(scenario);
    output::numbered(&base)
        .find_map(|p| output::claim(&p, output::Layout::run(), false).ok())
        .ok_or_else(|| anyhow::anyhow!("no free run directory next to {}", base.display()))
}

/// An `--out` that cannot be used, said as the option it came from.
fn out_error(e: output::OutputError) -> anyhow::Error {
    match e {
        output::OutputError::Refused { .. } => e.into(),
        e => anyhow::anyhow!("--out {e}"),
    }
}

/// Remove what a start that recorded nothing left, unless its logs say why it failed (a retry
/// into the same directory clears them).
fn abandon_if_empty(claimed: output::Claimed) {
    if !claimed.recorded() && !claimed.has_logs() {
        let dir = claimed.dir.clone();
        if let Err(e) = claimed.abandon() {
            eprintln!("warning: cleaning up {}: {e}", dir.display());
        }
    }
}

/// A `--seconds` value: a finite number of seconds > 0.
fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 => Ok(t),
        Ok(t) => Err(format!("must be a finite number of seconds > 0, got {t}")),
        Err(e) => Err(format!("{s:?} is not a number of seconds: {e}")),
    }
}

async fn up_cmd(args: UpArgs) -> anyhow::Result<()> {
    let mut overrides = args.set.clone();
    if let Some(n) = args.agents {
        overrides.push(format!("agents={n}"));
    }
    if let Some(t) = args.seconds {
        overrides.push(format!("duration={t:?}"));
    }
    let scenario = scenarios::load(args.scenario.as_deref(), &overrides, args.seed)?;
    let claimed = run_dir(args.out.as_deref(), &scenario, args.force)?;
    let out = claimed.dir.clone();
    let exe = std::env::current_exe().context("locating the stmr binary")?;
    let bin_dir = exe.parent().map(PathBuf::from).unwrap_or_default();
    let bar = progress_bar(
        scenario.ticks() + 1,
        format!("{} seed {}: {} agent processes", scenario.name, scenario.seed, scenario.agents),
    );
    let opts = UpOptions {
        scenario,
        out: out.clone(),
        realtime: args.realtime,
        swarm: args.swarm.clone(),
        port: args.port,
        connect: args.connect.clone(),
        topology: args.router,
        bin_dir,
        no_monitor: args.no_monitor,
        deadline_ms: args.deadline_ms,
        announce: true,
    };
    let outcome = up(&opts, stmr_net::shutdown_signal(false), |tick, _| bar.set_position(tick + 1)).await;
    bar.finish_and_clear();
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            abandon_if_empty(claimed);
            return Err(e.into());
        }
    };
    let recorded = claimed.recorded();
    abandon_if_empty(claimed);
    let summary = Summary::read(&outcome.summary).ok();
    if let Some(summary) = &summary {
        if args.json {
            out!("{}", serde_json::to_string_pretty(summary)?);
        } else {
            print_table(summary, &out);
        }
    }
    if !args.no_report && outcome.summary.is_file() {
        match write_report(&out) {
            Ok(()) if !args.json => out!("report in {}/report/report.md", out.display()),
            Ok(()) => {}
            Err(e) => eprintln!("warning: {e:#}"),
        }
    }
    if let Some(rt) = summary.as_ref().and_then(|s| s.runtime.as_ref()) {
        if let Some(line) = stmr_world::runtime::rejected_line(&rt.drops) {
            eprintln!("warning: {line} (by process and reason: summary.json, runtime.drops)");
        }
        if !rt.problems.is_empty() {
            eprintln!("run degraded: {}", rt.problems.join("; "));
        }
    }
    if outcome.failed.iter().any(|(n, _)| n == "stmr up") {
        match &summary {
            Some(s) => eprintln!(
                "interrupted: the {} ticks that ran are in {} (summary.json{}); `stmr-monitor report {}` reports on them",
                s.ticks + 1,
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
        Ok(())
    } else {
        let list: Vec<String> = outcome.failed.iter().take(3).map(|(n, s)| format!("{n}: {s}")).collect();
        let more = outcome.failed.len().saturating_sub(3);
        let more =
            if more > 0 { format!("\n… and {more} more (see {}/logs/)", out.display()) } else { String::new() };
        anyhow::bail!("{} process(es) failed:\n{}{more}", outcome.failed.len(), list.join("\n"))
    }
}

async fn floor_cmd(args: FloorArgs) -> anyhow::Result<()> {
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

/// The directory of a bench: `--out` under the overwrite rule, else the first free
/// `runs/bench[-run<k>]/`.
fn bench_dir(args: &BenchArgs) -> anyhow::Result<PathBuf> {
    if let Some(dir) = &args.out {
        return Ok(output::claim(dir, output::Layout::bench(), args.force).map_err(out_error)?.dir);
    }
    let base = PathBuf::from("runs/bench");
    output::numbered(&base)
        .find_map(|p| output::claim(&p, output::Layout::bench(), false).ok())
        .map(|c| c.dir)
        .ok_or_else(|| anyhow::anyhow!("no free bench directory next to {}", base.display()))
}

/// One case of `stmr bench --scale`, in the directory its parent claimed.
fn scale_case(args: &BenchArgs) -> anyhow::Result<()> {
    use stmr_lab::scale;
    let base = scenarios::load(Some(&args.scenario), &[], None)?;
    let seconds = args.seconds.unwrap_or(5.0);
    let parent = args.out.as_deref().context("--scale-case needs --out")?;
    if let Some(spec) = &args.scale_case {
        let (model, n) = spec.split_once(':').context("--scale-case is MODEL:N")?;
        let n: u32 = n.parse().context("--scale-case N")?;
        let overrides = [
            format!("agents={n}"),
            format!("render.model={model}"),
            format!("initial.side={}", scale::scaled_side(&base, n)),
            format!("duration={seconds}"),
        ];
        let scenario = scenarios::load(Some(&args.scenario), &overrides, None)?;
        let claimed = output::claim(&parent.join(format!("scale-{model}-{n}")), output::Layout::run(), true)?;
        let case = scale::run_case(&scenario, args.threads, &claimed.dir)?;
        claimed.abandon()?;
        out!("{}", serde_json::to_string(&case)?);
    }
    Ok(())
}

/// `stmr bench --scale`: each case in a child process, then the table, the fit and the plot.
fn scale_cmd(args: &BenchArgs, out: &Path) -> anyhow::Result<()> {
    use stmr_lab::scale;
    let base = scenarios::load(Some(&args.scenario), &[], None)?;
    let seconds = args.seconds.unwrap_or(5.0);
    let exe = std::env::current_exe().context("locating the stmr binary")?;
    let mut cases = Vec::new();
    out!(
        "{:<6} {:>6} {:>8} {:>9} {:>9} {:>9} {:>11} {:>9}",
        "model",
        "N",
        "threads",
        "ms/tick",
        "× real",
        "CPU s",
        "record ms",
        "peak MiB"
    );
    out!("{:<6} {:>6} {:>8} {:>9} {:>9} {:>9} {:>11} {:>9}", "", "", "", "", "", "", "mean/max", "");
    for model in &args.scale_models {
        for &n in &args.scale_agents {
            let output = std::process::Command::new(&exe)
                .args(["bench", "--scenario", &args.scenario, "--out"])
                .arg(out)
                .args(["--seconds", &seconds.to_string(), "--threads", &args.threads.to_string()])
                .args(["--scale-case", &format!("{model}:{n}")])
                .stderr(std::process::Stdio::inherit())
                .output()
                .context("starting a scale case")?;
            anyhow::ensure!(output.status.success(), "the case {model}:{n} failed ({})", output.status);
            let line = String::from_utf8_lossy(&output.stdout);
            let case: scale::ScaleCase =
                serde_json::from_str(line.trim()).with_context(|| format!("reading the case {model}:{n}: {line}"))?;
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
            cases.push(case);
        }
    }
    let fits = scale::write_outputs(out, &base, seconds, &cases, &args.scale_models)?;
    for (model, k) in &fits {
        out!("{model}: time per tick grows as N^{k:.2} from N = 100 on");
    }
    out!("machine: {}; wrote {}/scale.{{json,csv,png,svg}}", stmr_lab::bench::machine(), out.display());
    Ok(())
}

async fn bench_cmd(args: BenchArgs, out: PathBuf) -> anyhow::Result<()> {
    let scenario = scenarios::load(Some(&args.scenario), &[], None)?;
    let exe = std::env::current_exe().context("locating the stmr binary")?;
    let opts = stmr_lab::bench::BenchOptions {
        scenario,
        bin_dir: exe.parent().map(PathBuf::from).unwrap_or_default(),
        out: out.clone(),
        lockstep: args.lockstep.clone(),
        realtime: args.realtime.clone(),
        seconds: args.seconds.unwrap_or(20.0),
        topology: args.router,
    };
    let json = args.json;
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

fn paper_cmd(args: &PaperArgs) -> anyhow::Result<()> {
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
    out!("{:<6} {:<40} measured  ((r): a revised criterion, its verdict kept but not counted)", "", "claim");
    for c in &out.table.claims {
        let verdict = match (c.reproduced, c.revised.is_some()) {
            (true, true) => "ok (r)",
            (false, true) => "NO (r)",
            (true, false) => "ok",
            (false, false) => "NO",
        };
        out!("{verdict:<6} {:<40} {}", c.id, c.measured);
    }
    out!();
    out!(
        "{} of {} claims reproduced ({} criteria revised to test the paper's sentence as written; under the first criteria: {} of {}); {} runs and {} figures in {:.1} s",
        out.table.reproduced,
        out.table.total,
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

/// `stmr sweep`: validate every point first, then run what is not done yet on `--jobs`
/// threads, appending each finished run to `OUT/done.jsonl` (so Ctrl-C or a crash loses only the
/// runs in progress), and write the tables and figures once all are done.
fn sweep_cmd(args: &SweepArgs) -> anyhow::Result<()> {
    use std::io::Write as _;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use stmr_run::sweep::{RunRow, SweepSpec, parse_axis, parse_seeds, points, run_one, write_outputs};

    let grid = args.grid.iter().map(|g| parse_axis(g)).collect::<Result<Vec<_>, _>>()?;
    for (i, a) in grid.iter().enumerate() {
        if grid[..i].iter().any(|b| b.key == a.key) {
            anyhow::bail!("--grid {}: the key is given by two --grid", a.key);
        }
        if args.set.iter().any(|s| s.split_once('=').is_some_and(|(k, _)| k.trim() == a.key)) {
            anyhow::bail!("--grid {}: the key is also fixed by --set", a.key);
        }
    }
    anyhow::ensure!(args.proximity.is_finite() && args.proximity > 0.0, "--proximity must be > 0 m");
    let seeds = parse_seeds(&args.seeds)?;
    let spec = SweepSpec {
        scenario: args.scenario.clone(),
        set: args.set.clone(),
        grid,
        seeds,
        seconds: args.seconds,
        proximity: args.proximity,
    };
    let pts = points(&spec.grid);
    anyhow::ensure!(
        pts.len() <= stmr_run::sweep::MAX_POINTS,
        "the grid has {} points, more than {}",
        pts.len(),
        stmr_run::sweep::MAX_POINTS
    );
    // Every point's scenario first: a bad value stops the sweep before any run.
    let mut scenarios = Vec::with_capacity(pts.len());
    for (i, p) in pts.iter().enumerate() {
        let s = scenarios::load(Some(&spec.scenario), &spec.overrides(p), None).with_context(|| {
            let at: Vec<String> = p.iter().map(|(k, v)| format!("{k}={v}")).collect();
            format!("grid point {i} ({})", at.join(", "))
        })?;
        scenarios.push(s);
    }
    // The output directory: this sweep's, resumed, or a fresh one.
    let spec_path = args.out.join("sweep.json");
    let done_path = args.out.join("done.jsonl");
    let spec_json = serde_json::to_string_pretty(&spec)?;
    let same = std::fs::read_to_string(&spec_path)
        .is_ok_and(|old| serde_json::from_str::<SweepSpec>(&old).is_ok_and(|o| o == spec));
    if !same {
        output::claim(&args.out, output::Layout::sweep(), args.force).map_err(|e| match e {
            output::OutputError::Taken(..) => anyhow::anyhow!(
                "{} holds another sweep ({}): give another --out, or --force to start afresh there",
                args.out.display(),
                spec_path.display()
            ),
            e => e.into(),
        })?;
    }
    std::fs::write(&spec_path, spec_json + "\n").with_context(|| format!("writing {}", spec_path.display()))?;
    let mut rows: Vec<RunRow> = Vec::new();
    if let Ok(text) = std::fs::read_to_string(&done_path) {
        // A line cut short by a kill is only a run to do again.
        rows.extend(text.lines().filter_map(|l| serde_json::from_str::<RunRow>(l).ok()));
    }
    let done: std::collections::BTreeSet<(usize, u64)> = rows.iter().map(|r| (r.point, r.seed)).collect();
    let todo: Vec<(usize, u64)> =
        (0..pts.len()).flat_map(|p| spec.seeds.iter().map(move |&s| (p, s))).filter(|k| !done.contains(k)).collect();
    let total = pts.len() * spec.seeds.len();
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get))
        .clamp(1, 256);
    if !done.is_empty() {
        eprintln!("resuming: {} of {total} runs already done", done.len());
    }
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
    let bar = progress_bar(todo.len() as u64, format!("sweep {} ({} runs, {jobs} at once)", spec.scenario, todo.len()));
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&done_path)
        .with_context(|| format!("opening {}", done_path.display()))?;
    let next = AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel::<anyhow::Result<RunRow>>();
    let failure: anyhow::Result<()> = std::thread::scope(|scope| {
        for _ in 0..jobs.min(todo.len().max(1)) {
            let tx = tx.clone();
            let (todo, next, interrupted, scenarios, pts, spec) = (&todo, &next, &interrupted, &scenarios, &pts, &spec);
            scope.spawn(move || {
                loop {
                    if interrupted.load(Ordering::Relaxed) {
                        return;
                    }
                    let Some(&(point, seed)) = todo.get(next.fetch_add(1, Ordering::Relaxed)) else { return };
                    let mut scenario = scenarios[point].clone();
                    scenario.seed = seed;
                    let dir = args.keep_runs.then(|| args.out.join("runs").join(format!("p{point}-s{seed}")));
                    // What a killed run left is no run; anything not a run's stops the sweep.
                    let claimed = dir.as_deref().map(|d| output::claim(d, output::Layout::run(), true)).transpose();
                    let r = claimed
                        .map_err(anyhow::Error::from)
                        .and_then(|_| run_one(&scenario, dir.as_deref(), spec.proximity).map_err(Into::into))
                        .map(|measures| RunRow { point, seed, values: pts[point].clone(), measures })
                        .with_context(|| format!("run of point {point}, seed {seed}"));
                    let failed = r.is_err();
                    if tx.send(r).is_err() || failed {
                        interrupted.store(true, Ordering::Relaxed);
                        return;
                    }
                }
            });
        }
        drop(tx);
        for r in rx {
            let row = r?;
            writeln!(log, "{}", serde_json::to_string(&row)?).with_context(|| done_path.display().to_string())?;
            log.flush().with_context(|| done_path.display().to_string())?;
            rows.push(row);
            bar.inc(1);
        }
        Ok(())
    });
    bar.finish_and_clear();
    failure?;
    if rows.len() < total {
        eprintln!(
            "interrupted: {} of {total} runs done, kept in {}; run the same command again to resume",
            rows.len(),
            done_path.display()
        );
        std::process::exit(130);
    }
    write_outputs(&args.out, &spec, &rows)
        .with_context(|| format!("writing the results into {}", args.out.display()))?;
    let wall: f64 = rows.iter().map(|r| r.measures.wall_seconds).sum();
    out!(
        "{total} runs ({} points × {} seeds, {:.1} s of runs on {jobs} threads); wrote {}/{{summary.md,runs.csv,runs.json,points.csv,plots/}}",
        pts.len(),
        spec.seeds.len(),
        wall,
        args.out.display()
    );
    Ok(())
}

fn sim(args: &SimArgs) -> anyhow::Result<()> {
    let scenario = scenarios::load(args.scenario.as_deref(), &args.set, args.seed)?;
    let claimed = run_dir(args.out.as_deref(), &scenario, args.force)?;
    let dir = claimed.dir.clone();
    let bar = progress_bar(scenario.ticks() + 1, format!("{} seed {}", scenario.name, scenario.seed));
    let summary = simulate_to_dir(&scenario, &dir, args.threads, |tick| {
        if tick % 20 == 0 {
            bar.set_position(tick + 1);
        }
    });
    bar.finish_and_clear();
    let summary = match summary {
        Ok(s) => s,
        Err(e) => {
            abandon_if_empty(claimed);
            return Err(anyhow::Error::from(e).context(format!("running {}", scenario.name)));
        }
    };
    if args.json {
        out!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary, &dir);
    }
    if !args.no_report {
        match write_report(&dir) {
            Ok(()) if !args.json => out!("report in {}/report/report.md", dir.display()),
            Ok(()) => {}
            Err(e) => eprintln!("warning: {e:#}"),
        }
    }
    Ok(())
}

/// A speed-up as people read it: `340×`, `2.4×`, `0.31×`.
fn speed_up(x: f64) -> String {
    if x >= 10.0 {
        format!("{x:.0}×")
    } else if x >= 1.0 {
        format!("{x:.1}×")
    } else {
        format!("{x:.2}×")
    }
}

/// How a value is spelled in JSON (a kebab-case enum: its name, unquoted).
fn json_name<T: serde::Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(name)) => name,
        Ok(other) => other.to_string(),
        Err(_) => "?".to_owned(),
    }
}

fn print_table(s: &Summary, dir: &std::path::Path) {
    let sc = &s.scenario;
    let (ticks, dt) = (s.ticks, s.dt);
    let sim_seconds = ticks as f64 * dt;
    let wall = s.wall_seconds;
    let min_dwell = s.agents.iter().filter_map(|a| a.average_dwell_time).fold(f64::INFINITY, f64::min);
    let max_switches = s.agents.iter().map(|a| a.switches).max().unwrap_or(0);
    let mode = s.runtime.as_ref().map_or("in-process".to_owned(), |rt| json_name(&rt.mode));
    out!("run        {} (seed {}), {} agents, {ticks} ticks of {dt} s, {mode}", sc.name, s.seed, s.n);
    let gain = json_name(&sc.controller.gain);
    let flow = match sc.render.flow {
        stmr_config::scenario::FlowForm::Image => {
            let c = &sc.camera;
            format!("flow measured on images ({}, {} px, {} Hz)", json_name(&c.algorithm), c.pixels, c.rate)
        }
        form => format!("{} flow", json_name(&form)),
    };
    out!("controller {} (gain {gain}), render {}, {flow}", json_name(&sc.controller.kind), json_name(&sc.render.model));
    out!("wall       {wall:.3} s for {sim_seconds} s simulated ({} real time)", speed_up(sim_seconds / wall.max(1e-9)));
    out!();
    out!("{:<28} {:>12}", "final metric", "value");
    let m = s.final_metrics;
    let metric = |f: fn(&stmr_metrics::MetricsRow) -> f64| m.as_ref().map_or(f64::NAN, f);
    for (label, value) in [
        ("lambda2(G)", metric(|m| m.lambda2)),
        ("lambda2(G union)", metric(|m| m.lambda2_union)),
        ("attentional work", metric(|m| m.attentional_work)),
        ("polarisation", metric(|m| m.polarisation)),
        ("mean heading (rad)", metric(|m| m.mean_heading)),
        ("heading variance (rad^2)", metric(|m| m.heading_variance)),
        ("circular variance", metric(|m| m.circular_variance)),
    ] {
        out!("{label:<28} {value:>12.6}");
    }
    out!("{:<28} {:>12}", "switches (total / max)", format!("{} / {max_switches}", s.total_switches));
    if sc.dwell.enabled {
        out!("{:<28} {:>12.3}", "dwell bound Na (s)", s.average_dwell_time_bound);
    } else {
        out!("{:<28} {:>12}", "dwell bound Na (s)", "off");
    }
    if min_dwell.is_finite() {
        out!("{:<28} {:>12.3}", "min average dwell (s)", min_dwell);
    }
    if let Some(rt) = &s.runtime {
        let count = |kind: &str| rt.events.iter().filter(|e| e.kind == kind).count();
        out!("{:<28} {:>12}", "agents lost / rejoined", format!("{} / {}", count("lost"), count("rejoined")));
        out!("{:<28} {:>12}", "dropped inbound samples", rt.dropped_total);
        if let Some(l) = &rt.latency {
            out!("{:<28} {:>12.3}", "pose-to-command p50 (ms)", l.p50_ms);
            out!("{:<28} {:>12.3}", "pose-to-command p99 (ms)", l.p99_ms);
            out!("{:<28} {:>12}", "missed agent-ticks", l.missed_ticks);
        }
    }
    out!();
    out!("wrote {}/{{trajectories.csv,metrics.csv,summary.json}}", dir.display());
}
