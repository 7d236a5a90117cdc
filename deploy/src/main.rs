//! `stmr`: run an STMR swarm in one process (`stmr sim`) or as one process per agent over
//! Zenoh (`stmr up`), or host a router for agents on other machines (`stmr router`); sweeps,
//! the paper suite, benchmarks and robot sites. Each subcommand is one library call
//! (`stmr_run`, `stmr_lab`, `stmr_site`); this file parses, dispatches and maps errors to exit
//! codes.

mod cmd_lab;
mod cmd_run;
mod cmd_site;
mod show;

use clap::{Parser, Subcommand};
use cmd_lab::{BenchArgs, FloorArgs, PaperArgs};
use cmd_run::{SimArgs, SweepArgs, UpArgs};
use cmd_site::{DeployCommand, DocsArgs, RouterArgs};

/// `println!` that stops quietly when stdout is closed (`stmr scenarios | head`): the command
/// still finishes its work (a run directory, a report), it just has no one to tell.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

#[derive(Debug, Parser)]
#[command(
    name = "stmr",
    version,
    about = "Small-target motion reactive (STMR) robot swarm",
    after_help = stmr_net::docs::AFTER_HELP
)]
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
    /// List the built-in scenarios (`--format`: every key of a scenario file, with its default).
    Scenarios {
        /// Print the scenario file format instead: every section and key, its default and unit.
        #[arg(long)]
        format: bool,
    },
    /// Write man pages and shell completions of stmr, stmr-agent, stmr-world and stmr-monitor
    /// (each binary also answers `--man-page` and `--completions SHELL` itself).
    Docs(DocsArgs),
    /// Real robots: render the deployment files of a fleet.
    #[command(subcommand)]
    Deploy(DeployCommand),
}

fn main() -> std::process::ExitCode {
    if let Some(code) = stmr_net::docs::generate::<Cli>() {
        return code;
    }
    let cli = Cli::parse();
    // Log lines above a progress bar, not through it (and held while a dashboard is up).
    stmr_net::init_logging_through(|| show::LogWriter, matches!(cli.command, Command::Bench(_) | Command::Floor(_)));
    // `stmr up` holds pipes to every child (and perhaps the router), `stmr router` a connection per
    // client.
    let _ = stmr_net::raise_open_files_limit();
    let result = match cli.command {
        Command::Sim(args) => cmd_run::sim(&args),
        Command::Sweep(args) => cmd_run::sweep_cmd(&args),
        Command::Docs(args) => cmd_site::docs(&args),
        Command::Up(args) => tokio_main(cmd_run::up_cmd(args)),
        Command::Router(args) => tokio_main(cmd_site::router(args)),
        Command::Bench(args) => cmd_lab::bench(args),
        Command::Floor(args) => {
            // A client like an agent, with an agent's Zenoh runtimes.
            stmr_net::with_zenoh_runtime(stmr_net::SINGLE_THREAD_RUNTIME);
            tokio_main(cmd_lab::floor_cmd(args))
        }
        Command::Paper(args) => cmd_lab::paper_cmd(&args),
        Command::Deploy(DeployCommand::Render(args)) => cmd_site::render(&args),
        Command::Deploy(DeployCommand::Bundle(args)) => cmd_site::bundle(&args),
        Command::Scenarios { format: true } => {
            out!("{}", cmd_site::scenario_format().trim_end());
            Ok(())
        }
        Command::Scenarios { format: false } => {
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

fn tokio_main(f: impl std::future::Future<Output = anyhow::Result<()>>) -> anyhow::Result<()> {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?.block_on(f)
}
