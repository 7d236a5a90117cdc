//! `stmr-world`: the simulated world as its own process. It publishes every tick's raw poses as
//! one frame, collects each live agent's command and attention report, integrates, and records
//! the run directory (the same files as `stmr sim`).
//!
//! - lockstep (default): tick k's frame out, wait for every live agent's tick-k command (or the
//!   deadline), integrate, next tick. Deterministic: bit-identical to `stmr sim`.
//! - real time (`--realtime`): fixed-rate integration against the wall clock with each agent's
//!   latest command; a command older than the watchdog becomes a stop.
//! - `stmr-world relay --fleet FLEET.toml`: real robots. Their ROS 2 odometry arrives through
//!   Zenoh, is mapped into the arena and published as the agents' frames; the agents' commands go
//!   back to the robots as CDR `cmd_vel`, under a watchdog.
//! - `stmr-world fake-robots --fleet FLEET.toml`: N simulated Turtlebots behind a pretend
//!   zenoh-bridge-ros2dds, for testing the relay on one machine.

mod fake_robots_args;
mod relay_args;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::anyhow;
use clap::Parser;
use stmr_config::cli::ScenarioArgs;
use stmr_net::{Mode, ZenohArgs, init_logging, seconds, shutdown_signal};
use stmr_world::runtime::{self, Clock, Options};

#[derive(Debug, Parser)]
#[command(
    name = "stmr-world",
    version,
    about = "The STMR world process (simulated unicycles, or the relay for real robots)",
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    after_help = stmr_net::docs::AFTER_HELP
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Sub>,
    #[command(flatten)]
    run: Args,
}

#[derive(Debug, clap::Subcommand)]
enum Sub {
    /// Relay real robots: ROS 2 odometry in, agents' commands out as CDR cmd_vel (real time).
    Relay(relay_args::RelayArgs),
    /// Simulated Turtlebots behind a pretend zenoh-bridge-ros2dds (for tests).
    FakeRobots(fake_robots_args::FakeArgs),
}

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Integrate at a fixed rate against the wall clock instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Run directory [default: runs/<scenario>-<seed>/, or the first free
    /// runs/<scenario>-<seed>-run<k>/]. A recorded run there is not replaced
    /// without --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace a recorded run in --out: only a run directory's own files are removed, and a
    /// directory holding anything else is refused.
    #[arg(long)]
    force: bool,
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

fn main() -> ExitCode {
    if let Some(code) = stmr_net::docs::generate::<Cli>() {
        return code;
    }
    // Zenoh's runtimes on one thread, also when the world hosts the router of `stmr up`: 15–25 %
    // less CPU per tick than Zenoh's default pools, the same p99 latency (stmr bench).
    stmr_net::with_zenoh_runtime(stmr_net::SINGLE_THREAD_RUNTIME);
    init_logging();
    let cli = Cli::parse();
    // A connection per agent when it hosts the router.
    let _ = stmr_net::raise_open_files_limit();
    let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("stmr-world: error: tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result = match cli.command {
        None => runtime.block_on(start(cli.run)),
        Some(Sub::Relay(a)) => runtime.block_on(relay_args::main(a)),
        Some(Sub::FakeRobots(a)) => runtime.block_on(fake_robots_args::main(a)),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // Stopped by a signal (Ctrl-C, `systemctl stop`): said as what it is, with the
        // conventional status 128 + the signal, not as an error.
        Err(e)
            if e.downcast_ref::<runtime::RunError>()
                .is_some_and(|r| matches!(r, runtime::RunError::Interrupted { .. })) =>
        {
            eprintln!("stmr-world: {e:#}");
            stmr_net::signal_exit_status().map_or(ExitCode::FAILURE, ExitCode::from)
        }
        Err(e) => {
            eprintln!("stmr-world: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn start(args: Args) -> anyhow::Result<()> {
    if !args.scenario.given() {
        anyhow::bail!(
            "which scenario? give a scenario file or the name of a built-in one ({})",
            stmr_config::builtin::names()
        );
    }
    let scenario = args.scenario.load(&[])?;
    let swarm = args.zenoh.swarm()?;
    let mut zenoh = args.zenoh.clone();
    if zenoh.mode == Some(Mode::Router) {
        zenoh.frame_limit.get_or_insert(stmr_net::WORLD_ROUTER_FRAME_HZ.min(zenoh.link_limit));
    }
    let session = zenoh.open(Mode::Client).await?;
    let base = PathBuf::from("runs").join(format!("{}-{}", scenario.name, scenario.seed));
    let out =
        stmr_rundir::output::recording_dir(args.out.as_deref(), &base, args.force).map_err(|e| anyhow!("--out {e}"))?;
    let clock = if args.realtime {
        Clock::Realtime { watchdog: Duration::from_millis(args.watchdog_ms) }
    } else {
        Clock::Lockstep { deadline: Duration::from_millis(args.deadline_ms) }
    };
    let options = Options {
        swarm,
        scenario,
        out,
        clock,
        start_timeout: seconds("--start-timeout", args.start_timeout)?,
        wait_monitor: args.wait_monitor,
    };
    let result = runtime::run(&session, options, shutdown_signal(args.parent_watch)).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    result?;
    Ok(())
}
