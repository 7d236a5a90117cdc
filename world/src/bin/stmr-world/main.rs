//! `stmr-world`: the simulated world as its own process. It publishes every tick's raw poses as
//! one frame, collects each live agent's command and attention report, integrates, and records
//! the run directory (the same files as `stmr sim`).
//!
//! - lockstep (default): tick k's frame out, wait for every live agent's tick-k command (or the
//!   deadline), integrate, next tick. Deterministic: bit-identical to `stmr sim`.
//! - real time (`--realtime`): fixed-rate integration against the wall clock with each agent's
//!   latest command; a command older than the watchdog becomes a stop.

mod net;
mod run;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, anyhow};
use clap::Parser;
use stmr_proto::Scenario;
use stmr_proto::net::{Mode, ZenohArgs, init_logging};

#[derive(Debug, Parser)]
#[command(name = "stmr-world", version, about = "The STMR world process (simulated unicycles)")]
pub struct Args {
    /// Scenario file (TOML).
    #[arg(long)]
    scenario: PathBuf,
    /// Override a scenario value (KEY=VALUE).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Seed of the initial conditions (overrides the file's).
    #[arg(long)]
    seed: Option<u64>,
    /// Integrate at a fixed rate against the wall clock instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Run directory [default: runs/<scenario>-<seed>/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Lockstep: how long to wait for a tick's commands before declaring the missing agents lost (ms).
    #[arg(long, default_value_t = 1000)]
    deadline_ms: u64,
    /// Real time: a command older than this becomes a stop (ms).
    #[arg(long, default_value_t = 500)]
    watchdog_ms: u64,
    /// How long to wait for all agents (and the monitor, with --wait-monitor) before tick 0 (s).
    #[arg(long, default_value_t = 60.0)]
    start_timeout: f64,
    /// Do not start before a monitor is present.
    #[arg(long)]
    wait_monitor: bool,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Stop when standard input closes (set by `stmr up`, which holds the other end).
    #[arg(long, hide = true)]
    parent_watch: bool,
}

impl Args {
    fn deadline(&self) -> Duration {
        Duration::from_millis(self.deadline_ms)
    }
    fn watchdog(&self) -> Duration {
        Duration::from_millis(self.watchdog_ms)
    }
}

fn main() -> ExitCode {
    init_logging();
    let args = Args::parse();
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("stmr-world: error: tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(start(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-world: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn start(args: Args) -> anyhow::Result<()> {
    let text =
        std::fs::read_to_string(&args.scenario).with_context(|| format!("reading {}", args.scenario.display()))?;
    let mut scenario = Scenario::from_toml_with_overrides(&text, &args.scenario.display().to_string(), &args.set)?;
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    let out =
        args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", scenario.name, scenario.seed)));
    let swarm = args.zenoh.swarm()?;
    let session =
        zenoh::open(args.zenoh.config(Mode::Client)?).await.map_err(|e| anyhow!("opening zenoh session: {e}"))?;
    let result = run::run(&args, &session, &swarm, &scenario, &out).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    result
}
