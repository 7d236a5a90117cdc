//! `stmr-agent`: one STMR agent as its own process. The loop is [`stmr_agent::runtime::run`];
//! this binary parses the arguments, opens the session and hands over the shutdown signal.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::anyhow;
use clap::Parser;
use stmr_agent::runtime::{self, Options, ScenarioSource};
use stmr_config::cli::ScenarioArgs;
use stmr_net::{Mode, ZenohArgs, init_logging, seconds, shutdown_signal};

#[derive(Debug, Parser)]
#[command(name = "stmr-agent", version, about = "One STMR agent process", after_help = stmr_net::docs::AFTER_HELP)]
struct Args {
    /// This agent's id (0..N−1).
    #[arg(long)]
    id: u32,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// A fleet file: its router (unless `--connect` is given) and its swarm, for the robot of
    /// this `--id`, so nothing is copied from it by hand.
    #[arg(long, value_name = "FLEET.toml", conflicts_with = "swarm")]
    fleet: Option<PathBuf>,
    /// The scenario; without one it is fetched from the world's `world/scenario`.
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// How long to wait for the world's scenario (s).
    #[arg(long, default_value_t = 60.0)]
    scenario_timeout: f64,
    /// Exit when the world announces the end of its run (for agents that a service manager
    /// restarts for the next run, as on real robots: a new run starts again at tick 0).
    #[arg(long)]
    exit_when_done: bool,
    /// Take the whole frame even when the world sends near frames (`sensing.frames`): the same
    /// decisions; on a host running many agents, its router then carries one frame a tick for
    /// all of them instead of each one's neighbourhood.
    #[arg(long)]
    whole_frame: bool,
    /// Stop when standard input closes (set by `stmr up`, which holds the other end).
    #[arg(long, hide = true)]
    parent_watch: bool,
}

fn main() -> ExitCode {
    if let Some(code) = stmr_net::docs::generate::<Args>() {
        return code;
    }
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

/// `--fleet`: the fleet's swarm, and its router unless `--connect` names one; `--id` must be one
/// of its robots.
fn apply_fleet(args: &mut Args) -> anyhow::Result<()> {
    let Some(path) = &args.fleet else { return Ok(()) };
    let (fleet, _) = stmr_config::cli::load_fleet(path)?;
    if !fleet.robots.iter().any(|r| r.id == args.id) {
        anyhow::bail!(
            "--id {}: {} has no robot of that id (its robots: {})",
            args.id,
            path.display(),
            fleet.robots.iter().map(|r| r.id.to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    args.zenoh.swarm.clone_from(&fleet.swarm);
    if args.zenoh.connect.is_empty() {
        args.zenoh.connect.push(fleet.router);
    }
    Ok(())
}

async fn run(mut args: Args) -> anyhow::Result<()> {
    apply_fleet(&mut args)?;
    let scenario = if args.scenario.given() {
        ScenarioSource::Given(Box::new(args.scenario.load(&[])?))
    } else if !args.scenario.set.is_empty() || args.scenario.seed.is_some() {
        anyhow::bail!("--set and --seed change a scenario given here; without one, the world's is used as it is");
    } else {
        ScenarioSource::FromWorld(seconds("--scenario-timeout", args.scenario_timeout)?)
    };
    let options = Options {
        id: args.id,
        swarm: args.zenoh.swarm()?,
        scenario,
        exit_when_done: args.exit_when_done,
        whole_frame: args.whole_frame,
    };
    let session = args.zenoh.open(Mode::Client).await?;
    let result = runtime::run(&session, options, shutdown_signal(args.parent_watch)).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    result?;
    Ok(())
}
