//! `stmr-world fake-robots`: the arguments of [`stmr_world::runtime::fake_robots::run`], N
//! simulated Turtlebots behind a pretend zenoh-bridge-ros2dds (or rmw_zenoh).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::anyhow;
use stmr_config::cli::FleetArgs;
use stmr_net::{Mode, shutdown_signal};
use stmr_world::fake_robot::Noise;
use stmr_world::runtime::fake_robots::{self, FakeOptions};
use stmr_world::runtime::inbound::fleet_client;

#[derive(Debug, clap::Args)]
pub struct FakeArgs {
    /// One fake robot per entry of the fleet file, starting at its offset.
    #[command(flatten)]
    fleet: FleetArgs,
    /// Play only this robot of the fleet (repeat for several): on a secured site each robot's
    /// bridge has its own certificate, so one process per robot, each with its own --config.
    #[arg(long = "robot", value_name = "ID")]
    robots: Vec<u32>,
    /// Router endpoint, instead of the fleet file's `router`.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Option<String>,
    /// A Zenoh JSON5 configuration file, applied first (e.g. a robot's rendered
    /// `zenoh-bridge-ros2dds.json5`: TLS with that robot's bridge certificate).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Write truth.csv (true arena poses), odom.csv (every odometry sample as published) and
    /// commands.csv (every command received) here, times in seconds since the Unix epoch.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Odometry rate (Hz).
    #[arg(long, default_value_t = 20.0)]
    rate: f64,
    /// Standard deviation of the odometry position noise (m).
    #[arg(long, default_value_t = 0.0)]
    noise_xy: f64,
    /// Standard deviation of the odometry heading noise (rad).
    #[arg(long, default_value_t = 0.0)]
    noise_theta: f64,
    /// Latency of the odometry: each sample is published this long after it was taken (ms).
    #[arg(long, default_value_t = 0)]
    odom_latency_ms: u64,
    /// Latency of the commands: each is applied this long after it arrived (ms).
    #[arg(long, default_value_t = 0)]
    cmd_latency_ms: u64,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop when stdin closes.
    #[arg(long, hide = true)]
    parent_watch: bool,
}

pub async fn main(args: FakeArgs) -> anyhow::Result<()> {
    let (mut fleet, _) = args.fleet.load()?;
    if !args.robots.is_empty() {
        let ids: Vec<u32> = fleet.robots.iter().map(|r| r.id).collect();
        if let Some(missing) = args.robots.iter().find(|id| !ids.contains(id)) {
            anyhow::bail!("--robot {missing}: the fleet has robots {ids:?} only");
        }
        fleet.robots.retain(|r| args.robots.contains(&r.id));
    }
    let opts = FakeOptions {
        rate: args.rate,
        noise: Noise { xy: args.noise_xy, theta: args.noise_theta },
        odom_latency: Duration::from_millis(args.odom_latency_ms),
        cmd_latency: Duration::from_millis(args.cmd_latency_ms),
        seed: args.seed,
        records: args.out.clone(),
    };
    opts.check()?;
    let session = fleet_client(&fleet, args.connect.as_deref(), args.config.as_deref()).open(Mode::Client).await?;
    let result = fake_robots::run(&session, &fleet, &opts, shutdown_signal(args.parent_watch)).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    Ok(result?)
}
