//! N fake Turtlebots behind a pretend zenoh-bridge-ros2dds (or rmw_zenoh, per the fleet's key
//! mapping), for testing the relay on one machine. Each starts at rest at its fleet offset,
//! publishes CDR odometry in its own odometry frame at a fixed rate with seeded noise and
//! latency, and obeys CDR `cmd_vel` of its fleet type. With a record directory it writes what it
//! really did: `truth.csv` (true arena poses), `odom.csv` (every odometry sample as published)
//! and `commands.csv` (every command received), times in seconds since the Unix epoch.

use std::fs::File;
use std::future::Future;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use stmr_config::fleet::{Fleet, KeyMapping};
use stmr_net::payload;
use stmr_proto::drops::SharedDrops;
use stmr_ros2::{RmwAttachment, RosError, encode_cdr, publisher_gid};
use tokio::sync::mpsc::unbounded_channel;
use tracing::{info, warn};
use zenoh::Session;
use zenoh::qos::CongestionControl;

use super::inbound::dropped;
use crate::fake_robot::{Delay, FakeRobot, Noise};
use crate::odometry::decode_cmd_vel;

/// How the fake robots behave.
#[derive(Debug, Clone)]
pub struct FakeOptions {
    /// Odometry rate (Hz), in (0, 1000].
    pub rate: f64,
    /// Standard deviations of the odometry's position (m) and heading (rad) noise.
    pub noise: Noise,
    /// Each odometry sample is published this long after it was taken.
    pub odom_latency: Duration,
    /// Each command is applied this long after it arrived.
    pub cmd_latency: Duration,
    /// Seed of the noise.
    pub seed: u64,
    /// Where to write truth.csv, odom.csv and commands.csv.
    pub records: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum FakeError {
    #[error("{0}")]
    Invalid(String),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("encoding odometry: {0}")]
    Ros(#[from] RosError),
    #[error("{}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
}

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// The three record files.
struct Records {
    dir: PathBuf,
    truth: BufWriter<File>,
    odom: BufWriter<File>,
    commands: BufWriter<File>,
}

impl Records {
    fn create(dir: &Path) -> Result<Self, FakeError> {
        let io = |path: &Path| {
            let path = path.to_owned();
            move |source| FakeError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let open = |name: &str, header: &str| -> Result<BufWriter<File>, FakeError> {
            let path = dir.join(name);
            let mut w = BufWriter::new(File::create(&path).map_err(io(&path))?);
            writeln!(w, "{header}").map_err(io(&path))?;
            Ok(w)
        };
        Ok(Self {
            dir: dir.to_owned(),
            truth: open("truth.csv", "t,agent,x,y,theta,v,omega")?,
            odom: open("odom.csv", "t,agent,x,y,theta,v,omega")?,
            commands: open("commands.csv", "t,agent,v,omega")?,
        })
    }

    fn io(&self, source: std::io::Error) -> FakeError {
        FakeError::Io { path: self.dir.clone(), source }
    }

    fn flush(&mut self) -> Result<(), FakeError> {
        let r = self.truth.flush().and_then(|()| self.odom.flush()).and_then(|()| self.commands.flush());
        r.map_err(|e| self.io(e))
    }
}

impl FakeOptions {
    /// Refuse what no robot could do (a rate out of range, negative noise).
    pub fn check(&self) -> Result<(), FakeError> {
        if !(self.rate.is_finite() && self.rate > 0.0 && self.rate <= 1000.0) {
            return Err(FakeError::Invalid(format!("--rate must be in (0, 1000] Hz, got {}", self.rate)));
        }
        for (name, x) in [("--noise-xy", self.noise.xy), ("--noise-theta", self.noise.theta)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(FakeError::Invalid(format!("{name} must be finite and ≥ 0, got {x}")));
            }
        }
        Ok(())
    }
}

/// Run the fleet's fake robots on `session` until `shutdown`.
#[allow(clippy::too_many_lines)]
pub async fn run(
    session: &Session,
    fleet: &Fleet,
    opts: &FakeOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<(), FakeError> {
    opts.check()?;
    let err = |e: zenoh::Error| FakeError::Zenoh(e.to_string());
    let mut robots: Vec<FakeRobot> =
        fleet.robots.iter().map(|r| FakeRobot::new(r.clone(), opts.noise, opts.seed)).collect();
    let mut records = opts.records.as_deref().map(Records::create).transpose()?;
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
    let mut odom_line: Delay<(usize, Vec<u8>, [f64; 5])> = Delay::new(opts.odom_latency.as_secs_f64());
    let mut cmd_line: Delay<(usize, f64, f64)> = Delay::new(opts.cmd_latency.as_secs_f64());
    let mut sequence = 0i64;
    let mut interval = tokio::time::interval(Duration::from_secs_f64(1.0 / opts.rate));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    let started = Instant::now();
    let mut last = started;
    info!(robots = robots.len(), "fake robots up");
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            Some((i, v, omega, at)) = rx.recv() => {
                if let Some(rec) = records.as_mut() {
                    writeln!(rec.commands, "{at:?},{},{v:?},{omega:?}", robots[i].robot.id).map_err(|e| rec.io(e))?;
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
                        writeln!(rec.truth, "{stamp:?},{},{:?},{:?},{:?},{:?},{:?}", r.robot.id, r.x, r.y, r.theta, r.v, r.omega)
                            .map_err(|e| rec.io(e))?;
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
                        writeln!(rec.odom, "{:?},{},{:?},{:?},{:?},{:?},{:?}", unix_now(), fleet.robots[i].id, f[0], f[1], f[2], f[3], f[4])
                            .map_err(|e| rec.io(e))?;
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
    Ok(())
}
