//! `stmr-agent`: one STMR agent as its own process. The loop is [`stmr_agent::runtime::run`];
//! this binary parses the arguments, opens the session and hands over the shutdown signal.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, anyhow};
use clap::Parser;
use stmr_agent::runtime::{self, Options, ScenarioSource};
use stmr_config::Scenario;
use stmr_net::{Mode, ZenohArgs, init_logging, seconds, shutdown_signal};

#[derive(Debug, Parser)]
#[command(name = "stmr-agent", version, about = "One STMR agent process")]
struct Args {
    /// This agent's id (0..N−1).
    #[arg(long)]
    id: u32,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Scenario file; without it the scenario is fetched from the world's `world/scenario`.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Override a scenario value of `--scenario` (KEY=VALUE).
    #[arg(long = "set", value_name = "KEY=VALUE", requires = "scenario")]
    set: Vec<String>,
    /// How long to wait for the world's scenario (s).
    #[arg(long, default_value_t = 60.0)]
    scenario_timeout: f64,
    /// Exit when the world announces the end of its run (for agents that a service manager
    /// restarts for the next run, as on real robots: a new run starts again at tick 0).
    #[arg(long)]
    exit_when_done: bool,
    /// Stop when standard input closes (set by `stmr up`, which holds the other end).
    #[arg(long, hide = true)]
    parent_watch: bool,
}

fn main() -> ExitCode {
    // An agent decides on one frame at a time: Zenoh's runtimes on one thread.
    stmr_net::with_zenoh_runtime(stmr_net::SINGLE_THREAD_RUNTIME);
    init_logging();
    let args = Args::parse();
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("stmr-agent: error: starting the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-agent: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn run(args: Args) -> anyhow::Result<()> {
    let scenario = match &args.scenario {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            let s = Scenario::from_toml_with_overrides(&text, &path.display().to_string(), &args.set)?;
            ScenarioSource::Given(Box::new(s))
        }
        None => ScenarioSource::FromWorld(seconds("--scenario-timeout", args.scenario_timeout)?),
    };
    let options = Options { id: args.id, swarm: args.zenoh.swarm()?, scenario, exit_when_done: args.exit_when_done };
    let session = args.zenoh.open(Mode::Client).await?;
    let result = runtime::run(&session, options, shutdown_signal(args.parent_watch)).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    result?;
    Ok(())
}
