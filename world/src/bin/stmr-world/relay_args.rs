//! `stmr-world relay`: the world for real robots ([`stmr_world::runtime::run`] with
//! [`Clock::Relay`]). This file resolves the fleet, its scenario and the session.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, anyhow};
use stmr_config::cli::{FleetArgs, ScenarioArgs, fleet_scenario};
use stmr_net::{Mode, seconds, shutdown_signal};
use stmr_world::runtime::inbound::fleet_client;
use stmr_world::runtime::{self, Clock, Options};

#[derive(Debug, clap::Args)]
pub struct RelayArgs {
    #[command(flatten)]
    fleet: FleetArgs,
    /// The scenario, instead of the one the fleet file names; `--set` applies after the fleet
    /// file's `set`.
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Run directory [default: runs/<scenario>-relay/, or the first free
    /// runs/<scenario>-relay-run<k>/]. A recorded run there is not replaced
    /// without --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace a recorded run in --out: only a run directory's own files are removed, and a
    /// directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// Router endpoint, instead of the fleet file's `router`.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Option<String>,
    /// A Zenoh JSON5 configuration file, applied first (TLS, access control, …).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Watchdog limit (ms), instead of the fleet file's `watchdog_ms`.
    #[arg(long)]
    watchdog_ms: Option<u64>,
    /// How long to wait for every robot's odometry and every agent (and the monitor, with
    /// --wait-monitor) before tick 0 (s).
    #[arg(long, default_value_t = 60.0)]
    start_timeout: f64,
    /// Also wait for a monitor before tick 0, so that it sees the whole run.
    #[arg(long)]
    wait_monitor: bool,
    /// Allow a plain (unencrypted, unauthenticated) link to the router: `tcp/` or `udp/`. Refused
    /// otherwise, because on an open network anyone could then drive the robots. For a bench
    /// network, or robots simulated on this machine.
    #[arg(long)]
    insecure: bool,
    /// Stop when standard input closes.
    #[arg(long, hide = true)]
    parent_watch: bool,
}

/// The relay drives real robots: a plain link is refused unless asked for.
fn check_secure(endpoint: &str, insecure: bool) -> anyhow::Result<()> {
    let plain = ["tcp/", "udp/"].iter().any(|p| endpoint.starts_with(p));
    if plain && !insecure {
        anyhow::bail!(
            "{endpoint} is a plain link: anyone who can reach that router could drive the robots. Use a TLS \
             deployment (`stmr deploy render`, then `--connect tls/…` with its `--config`), or pass --insecure \
             on an isolated network"
        );
    }
    Ok(())
}

pub async fn main(args: RelayArgs) -> anyhow::Result<()> {
    let (fleet, text) = args.fleet.load()?;
    // The fleet's scenario unless one is named; the fleet's overrides, `--set`, one agent per robot.
    let named = if args.scenario.given() { None } else { Some(fleet_scenario(&args.fleet.fleet, &fleet)?) };
    let scenario = args.scenario.load_with(named, &fleet.set, &[format!("agents={}", fleet.len())])?;
    check_secure(args.connect.as_deref().unwrap_or(&fleet.router), args.insecure)?;
    let zargs = fleet_client(&fleet, args.connect.as_deref(), args.config.as_deref());
    let swarm = zargs.swarm()?;
    let session = zargs.open(Mode::Client).await?;
    let base = PathBuf::from("runs").join(format!("{}-relay", scenario.name));
    let out =
        stmr_rundir::output::recording_dir(args.out.as_deref(), &base, args.force).map_err(|e| anyhow!("--out {e}"))?;
    std::fs::write(out.join("fleet.toml"), &text).with_context(|| format!("writing {}/fleet.toml", out.display()))?;
    let watchdog = Duration::from_millis(args.watchdog_ms.unwrap_or(fleet.watchdog_ms));
    let options = Options {
        swarm,
        scenario,
        out,
        clock: Clock::Relay { fleet: Box::new(fleet), watchdog },
        start_timeout: seconds("--start-timeout", args.start_timeout)?,
        wait_monitor: args.wait_monitor,
    };
    let result = runtime::run(&session, options, shutdown_signal(args.parent_watch)).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    result?;
    Ok(())
}
