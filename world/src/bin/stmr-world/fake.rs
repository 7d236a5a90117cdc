//! `stmr-world fake-robots`: N simulated Turtlebots behind a pretend zenoh-bridge-ros2dds (or
//! rmw_zenoh, per the fleet's key mapping). Each starts at rest at its fleet offset, publishes
//! CDR odometry in its own odometry frame at a fixed rate with seeded noise and latency, and obeys
//! CDR `cmd_vel` of its fleet type. With `--out DIR` it records what it really did:
//! `truth.csv` (true arena poses), `odom.csv` (every odometry sample as published) and
//! `commands.csv` (every command received), times in seconds since the Unix epoch.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, anyhow};
use stmr_config::fleet::{Fleet, KeyMapping};
use stmr_net::{Mode, payload, seconds, shutdown_signal};
use stmr_proto::drops::SharedDrops;
use stmr_ros2::{RmwAttachment, encode_cdr, publisher_gid};
use stmr_world::fake::{Delay, FakeRobot, Noise};
use stmr_world::relay::decode_cmd_vel;
use tokio::sync::mpsc::unbounded_channel;
use tracing::{info, warn};
use zenoh::qos::CongestionControl;

use stmr_world::runtime::inbound::dropped;

#[derive(Debug, clap::Args)]
pub struct FakeArgs {
    /// Fleet file (TOML): one fake robot per entry, starting at its offset.
    #[arg(long)]
    fleet: PathBuf,
    /// Router endpoint, instead of the fleet file's `router`.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Option<String>,
    /// A Zenoh JSON5 configuration file, applied first (e.g. a robot's rendered
    /// `zenoh-bridge-ros2dds.json5`: TLS with that robot's bridge certificate).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Write truth.csv, odom.csv and commands.csv here.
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
    /// Stop when standard input closes.
    #[arg(long, hide = true)]
    parent_watch: bool,
}

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// The three record files.
struct Records {
    truth: BufWriter<File>,
    odom: BufWriter<File>,
    commands: BufWriter<File>,
}

impl Records {
    fn create(dir: &std::path::Path) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let open = |name: &str, header: &str| -> anyhow::Result<BufWriter<File>> {
            let path = dir.join(name);
            let mut w = BufWriter::new(File::create(&path).with_context(|| format!("creating {}", path.display()))?);
            writeln!(w, "{header}")?;
            Ok(w)
        };
        Ok(Self {
            truth: open("truth.csv", "t,agent,x,y,theta,v,omega")?,
            odom: open("odom.csv", "t,agent,x,y,theta,v,omega")?,
            commands: open("commands.csv", "t,agent,v,omega")?,
        })
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.truth.flush()?;
        self.odom.flush()?;
        self.commands.flush()
    }
}

#[allow(clippy::too_many_lines)]
pub async fn main(args: FakeArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.fleet).with_context(|| format!("reading {}", args.fleet.display()))?;
    let fleet = Fleet::from_toml_str(&text, &args.fleet.display().to_string())?;
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 1000.0) {
        anyhow::bail!("--rate must be in (0, 1000] Hz, got {}", args.rate);
    }
    for (name, x) in [("--noise-xy", args.noise_xy), ("--noise-theta", args.noise_theta)] {
        if !(x.is_finite() && x >= 0.0) {
            anyhow::bail!("{name} must be finite and ≥ 0, got {x}");
        }
    }
    let zargs = stmr_world::runtime::inbound::fleet_client(&fleet, args.connect.as_deref(), args.config.as_deref());
    let session = zargs.open(Mode::Client).await?;
    let err = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let noise = Noise { xy: args.noise_xy, theta: args.noise_theta };
    let mut robots: Vec<FakeRobot> = fleet.robots.iter().map(|r| FakeRobot::new(r.clone(), noise, args.seed)).collect();
    let mut records = args.out.as_deref().map(Records::create).transpose()?;
    let drops = SharedDrops::default();
    let (tx, mut rx) = unbounded_channel::<(usize, f64, f64, f64)>();
    let mut publishers = Vec::new();
    let mut subscribers = Vec::new();
    let zid = session.zid().to_le_bytes();
    for (i, r) in fleet.robots.iter().enumerate() {
        publishers.push(
            session.declare_publisher(r.odom_key()).congestion_control(CongestionControl::Block).await.map_err(err)?,
        );
        let (t, d, robot) = (tx.clone(), drops.clone(), r.clone());
        let sub = session
            .declare_subscriber(r.cmd_vel_key())
            .callback(move |s| {
                let key = s.key_expr().as_str();
                // rmw_zenoh drops samples without its attachment: so does a fake rmw_zenoh robot.
                if robot.mapping == KeyMapping::RmwZenoh {
                    let att = s.attachment().map(|a| a.to_bytes().into_owned()).unwrap_or_default();
                    if let Err(e) = RmwAttachment::decode(&att) {
                        dropped(&d, "cmd_vel", e.label(), &format!("{key}: {e}"));
                        return;
                    }
                }
                match decode_cmd_vel(&robot, &payload(&s)) {
                    Ok((v, omega)) => {
                        let _ = t.send((i, v, omega, unix_now()));
                    }
                    Err(e) => dropped(&d, "cmd_vel", e.label(), &format!("{key}: {e}")),
                }
            })
            .await
            .map_err(err)?;
        subscribers.push(sub);
    }
    let mut odom_line: Delay<(usize, Vec<u8>, [f64; 5])> = Delay::new(args.odom_latency_ms as f64 / 1e3);
    let mut cmd_line: Delay<(usize, f64, f64)> = Delay::new(args.cmd_latency_ms as f64 / 1e3);
    let mut sequence = 0i64;
    let period = seconds("1/--rate", 1.0 / args.rate).map_err(|e| anyhow!(e))?;
    let mut interval = tokio::time::interval(period);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let shutdown = shutdown_signal(args.parent_watch);
    tokio::pin!(shutdown);
    let started = Instant::now();
    let mut last = started;
    info!(robots = robots.len(), "fake robots up");
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            Some((i, v, omega, at)) = rx.recv() => {
                if let Some(rec) = records.as_mut() {
                    writeln!(rec.commands, "{at:?},{},{v:?},{omega:?}", robots[i].robot.id)?;
                }
                cmd_line.push(started.elapsed().as_secs_f64(), (i, v, omega));
            }
            _ = interval.tick() => {
                let now = Instant::now();
                let dt = now.duration_since(last).as_secs_f64();
                last = now;
                let t = started.elapsed().as_secs_f64();
                for (i, v, omega) in cmd_line.ready(t) {
                    robots[i].command(v, omega);
                }
                let stamp = unix_now();
                for (i, r) in robots.iter_mut().enumerate() {
                    r.step(dt);
                    if let Some(rec) = records.as_mut() {
                        writeln!(rec.truth, "{stamp:?},{},{:?},{:?},{:?},{:?},{:?}", r.robot.id, r.x, r.y, r.theta, r.v, r.omega)?;
                    }
                    let o = r.odometry(stamp);
                    let p = &o.pose.pose;
                    let fields = [p.position.x, p.position.y, p.orientation.yaw(), o.twist.twist.linear.x, o.twist.twist.angular.z];
                    odom_line.push(t, (i, encode_cdr(&o)?, fields));
                }
                for (i, bytes, f) in odom_line.ready(t) {
                    let put = publishers[i].put(bytes);
                    let put = if fleet.robots[i].mapping == KeyMapping::RmwZenoh {
                        sequence += 1;
                        let gid = publisher_gid(zid, fleet.robots[i].id);
                        #[allow(clippy::cast_possible_truncation)]
                        let ts = (unix_now() * 1e9) as i64;
                        put.attachment(RmwAttachment { sequence_number: sequence, source_timestamp: ts, source_gid: gid }.encode())
                    } else {
                        put
                    };
                    if let Err(e) = put.await {
                        warn!(error = %e, "could not publish odometry");
                        continue;
                    }
                    if let Some(rec) = records.as_mut() {
                        writeln!(rec.odom, "{:?},{},{:?},{:?},{:?},{:?},{:?}", unix_now(), fleet.robots[i].id, f[0], f[1], f[2], f[3], f[4])?;
                    }
                }
                if let Some(rec) = records.as_mut() {
                    rec.flush()?;
                }
            }
        }
    }
    if let Some(mut rec) = records {
        rec.flush()?;
    }
    let d = drops.snapshot();
    info!(drops = d.total(), by_reason = ?d.by_reason(), "fake robots stopping");
    drop(subscribers);
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    Ok(())
}
