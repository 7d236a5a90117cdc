//! `stmr-world relay`: the world for real robots. Every robot's odometry is decoded in a Zenoh
//! callback and kept as its latest; a fixed-rate clock (the scenario's dt) samples the latest
//! odometry of every robot into the agents' frame, exactly as the simulated world publishes it,
//! so unmodified `stmr-agent` processes steer real robots. Commands are forwarded to the robots
//! as they arrive (saturated, CDR `Twist` or `TwistStamped`); a robot whose agent falls silent,
//! leaves, or whose odometry stops is sent zero velocity every tick until it recovers; and when
//! the relay stops, for whatever reason, every robot is sent zero velocity first.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, anyhow};
use stmr_config::Scenario;
use stmr_config::fleet::{Fleet, KeyMapping, Robot};
use stmr_net::{Mode, collect_drops, payload, seconds, shutdown_signal};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{Key, Swarm};
use stmr_proto::{AgentId, AttentionReport, ClockMode, ClockTick, Pose, PoseFrame, VelocityCommand, encode};
use stmr_ros2::{GID_SIZE, Odometry, RmwAttachment, decode_cdr};
use stmr_rundir::{Event, Latency, Recorder, RuntimeSummary};
use stmr_world::relay::{Hold, OdomRoutes, Watchdog, arena_pose, cmd_vel_payload, saturate};
use tokio::sync::mpsc::{UnboundedSender, unbounded_channel};
use tracing::{info, warn};
use zenoh::Session;
use zenoh::qos::CongestionControl;

use crate::net::{Inbound, declare, dropped};
use crate::run::DROPS_TIMEOUT;

#[derive(Debug, clap::Args)]
pub struct RelayArgs {
    /// Fleet file (TOML): robots, namespaces, key mappings, offsets, limits.
    #[arg(long)]
    fleet: PathBuf,
    /// Scenario file, instead of the one the fleet file names.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Override a scenario value (KEY=VALUE), after the fleet file's `set`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Run directory [default: runs/<scenario>-relay/].
    #[arg(long)]
    out: Option<PathBuf>,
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
    /// Stop when standard input closes.
    #[arg(long, hide = true)]
    parent_watch: bool,
}

/// Resolve the fleet's scenario: `--scenario`, else a file named relative to the fleet file,
/// else a built-in scenario; the fleet's overrides, then `--set`, then one agent per robot.
fn load_scenario(args: &RelayArgs, fleet: &Fleet) -> anyhow::Result<Scenario> {
    let (text, source) = if let Some(path) = &args.scenario {
        (
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
            path.display().to_string(),
        )
    } else {
        let base = args.fleet.parent().unwrap_or_else(|| Path::new("."));
        let path = base.join(&fleet.scenario);
        if path.is_file() {
            (
                std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?,
                path.display().to_string(),
            )
        } else {
            let stem = fleet.scenario.strip_suffix(".toml").unwrap_or(&fleet.scenario);
            let (name, text) = stmr_config::builtin::BUILTIN.iter().find(|(n, _)| *n == stem).ok_or_else(|| {
                let names: Vec<&str> = stmr_config::builtin::BUILTIN.iter().map(|(n, _)| *n).collect();
                anyhow!(
                    "{}: scenario {:?} is neither a file next to the fleet file nor a built-in scenario ({})",
                    args.fleet.display(),
                    fleet.scenario,
                    names.join(", ")
                )
            })?;
            ((*text).to_owned(), format!("deploy/scenarios/{name}.toml"))
        }
    };
    let mut overrides = fleet.set.clone();
    overrides.extend(args.set.iter().cloned());
    overrides.push(format!("agents={}", fleet.len()));
    Ok(Scenario::from_toml_with_overrides(&text, &source, &overrides)?)
}

pub async fn main(args: RelayArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.fleet).with_context(|| format!("reading {}", args.fleet.display()))?;
    let fleet = Fleet::from_toml_str(&text, &args.fleet.display().to_string())?;
    let scenario = load_scenario(&args, &fleet)?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-relay", scenario.name)));
    let zargs = crate::net::fleet_client(&fleet, args.connect.as_deref(), args.config.as_deref());
    let swarm = zargs.swarm()?;
    let session = zenoh::open(zargs.config(Mode::Client)?).await.map_err(|e| anyhow!("opening zenoh session: {e}"))?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(out.join("fleet.toml"), &text).with_context(|| format!("writing {}/fleet.toml", out.display()))?;
    let result = run(&args, &session, &swarm, &fleet, &scenario, &out).await;
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    result
}

/// A decoded odometry sample.
#[derive(Debug)]
struct OdomIn {
    robot: usize,
    odom: Box<Odometry>,
    at: Instant,
}

async fn subscribe_odometry(
    session: &Session,
    fleet: &Fleet,
    tx: &UnboundedSender<OdomIn>,
    drops: &SharedDrops,
) -> anyhow::Result<Vec<zenoh::pubsub::Subscriber<()>>> {
    let routes = OdomRoutes::new(fleet);
    let mut subs = Vec::new();
    for expr in OdomRoutes::subscriptions(fleet) {
        let (t, d, r) = (tx.clone(), drops.clone(), routes.clone());
        let sub = session
            .declare_subscriber(&expr)
            .callback(move |s| {
                let at = Instant::now();
                let key = s.key_expr().as_str();
                let Some(robot) = r.robot(key) else {
                    dropped(&d, "odom", "unknown-namespace", &key);
                    return;
                };
                match decode_cdr::<Odometry>(&payload(&s)) {
                    Ok(odom) => {
                        let _ = t.send(OdomIn { robot, odom: Box::new(odom), at });
                    }
                    Err(e) => dropped(&d, "odom", e.label(), &format!("{key}: {e}")),
                }
            })
            .await
            .map_err(|e| anyhow!("subscribing to {expr}: {e}"))?;
        subs.push(sub);
    }
    Ok(subs)
}

/// A robot's `cmd_vel` publisher (with rmw_zenoh's attachment when it needs one).
struct CmdOut {
    robot: Robot,
    publisher: zenoh::pubsub::Publisher<'static>,
    sequence: i64,
    gid: [u8; GID_SIZE],
}

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

impl CmdOut {
    /// Publish (v, ω), already saturated. Errors are logged by the caller.
    async fn send(&mut self, v: f64, omega: f64) -> anyhow::Result<()> {
        let stamp = unix_now();
        let bytes = cmd_vel_payload(&self.robot, v, omega, stamp)?;
        let put = self.publisher.put(bytes);
        let put = if self.robot.mapping == KeyMapping::RmwZenoh {
            self.sequence += 1;
            #[allow(clippy::cast_possible_truncation)] // ns since 1970 fit an i64 until 2262
            let source_timestamp = (stamp * 1e9) as i64;
            put.attachment(
                RmwAttachment { sequence_number: self.sequence, source_timestamp, source_gid: self.gid }.encode(),
            )
        } else {
            put
        };
        put.await.map_err(|e| anyhow!("publishing cmd_vel of robot {}: {e}", self.robot.id))
    }
}

/// Per-robot state of the relay.
struct RobotState {
    out: CmdOut,
    watchdog: Watchdog,
    odom: Option<Box<Odometry>>,
    /// Why it is held, when it is, and whether that hold was reported (the wait for a first
    /// command, at the start of every run, is not).
    hold: Option<(Hold, bool)>,
}

struct Relay<'a> {
    started: Instant,
    robots: Vec<RobotState>,
    recorder: &'a mut Recorder,
    events: Vec<Event>,
    watchdog: f64,
    odom_timeout: f64,
}

impl Relay<'_> {
    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn event(&mut self, tick: u64, agent: AgentId, kind: &str, detail: String) {
        info!(tick, agent, kind, %detail, "robot event");
        let e = Event { tick, agent, kind: kind.to_owned(), detail };
        if let Err(err) = self.recorder.event(&e) {
            warn!(error = %err, "could not record an event");
        }
        self.events.push(e);
    }

    /// A robot's latest odometry, as received.
    fn odometry(&mut self, o: OdomIn) {
        let t = o.at.saturating_duration_since(self.started).as_secs_f64();
        let r = &mut self.robots[o.robot];
        r.watchdog.last_odom = Some(t);
        r.odom = Some(o.odom);
    }

    /// Zero velocity to robot `i` (logged, never fatal: the other robots still need theirs).
    async fn stop(&mut self, i: usize) {
        if let Err(e) = self.robots[i].out.send(0.0, 0.0).await {
            warn!(error = %e, "could not send zero velocity");
        }
    }

    async fn stop_all(&mut self) {
        for i in 0..self.robots.len() {
            self.stop(i).await;
        }
    }

    /// Check every robot's watchdog at tick `k`: held robots get zero velocity (every tick, so a
    /// lost sample cannot leave one moving), and entering a hold is an event.
    async fn watch(&mut self, k: u64) {
        let now = self.now();
        for i in 0..self.robots.len() {
            let w = &self.robots[i].watchdog;
            let (check, never_commanded) = (w.check(now, self.watchdog, self.odom_timeout), w.last_cmd.is_none());
            match check {
                Ok(()) => {
                    if let Some((h, true)) = self.robots[i].hold.take() {
                        let id = self.robots[i].out.robot.id;
                        self.event(k, id, "resumed", format!("was held ({})", h.kind()));
                    }
                }
                Err(h) => {
                    let was = self.robots[i].hold;
                    // Never having commanded it yet is no event: that is how every run starts.
                    let quiet = never_commanded && h == Hold::NoAgent && was.is_none_or(|(_, told)| !told);
                    let announce = !quiet && was.is_none_or(|(w, _)| w != h);
                    self.robots[i].hold = Some((h, announce || was.is_some_and(|(w, told)| w == h && told)));
                    if announce {
                        let id = self.robots[i].out.robot.id;
                        let detail = match h {
                            Hold::AgentSilent => {
                                format!("no command for {} ms; stopped", (self.watchdog * 1e3).round())
                            }
                            Hold::OdometryStale => {
                                format!("no odometry for {} ms; stopped", (self.odom_timeout * 1e3).round())
                            }
                            Hold::NoAgent => "agent gone; stopped".to_owned(),
                        };
                        self.event(k, id, h.kind(), detail);
                    }
                    self.stop(i).await;
                }
            }
        }
    }

    /// The frame of tick `k`: the latest odometry of every robot that has sent any, in the arena
    /// frame; a robot whose odometry is stale stands where it was last seen, with zero velocity.
    fn frame(&self, k: u64, stamp: f64) -> PoseFrame {
        let now = self.now();
        let poses: Vec<Pose> = self
            .robots
            .iter()
            .filter_map(|r| {
                let odom = r.odom.as_ref()?;
                let mut p = arena_pose(&r.out.robot, odom, r.out.robot.id, k, stamp);
                if r.watchdog.last_odom.is_none_or(|t| now - t > self.odom_timeout) {
                    (p.v, p.omega) = (0.0, 0.0);
                }
                Some(p)
            })
            .collect();
        PoseFrame { tick: k, stamp, poses }
    }
}

#[allow(clippy::too_many_lines)]
async fn run(
    args: &RelayArgs,
    session: &Session,
    swarm: &Swarm,
    fleet: &Fleet,
    scenario: &Scenario,
    out: &Path,
) -> anyhow::Result<()> {
    let started = Instant::now();
    let err = |e: zenoh::Error| anyhow!("zenoh: {e}");
    let drops = SharedDrops::default();
    let (tx, mut rx) = unbounded_channel();
    let _inputs = declare(session, swarm, scenario, &tx, &drops).await?;
    let (otx, mut orx) = unbounded_channel();
    let _odom = subscribe_odometry(session, fleet, &otx, &drops).await?;
    let zid = session.zid().to_le_bytes();
    let mut robots = Vec::new();
    for r in &fleet.robots {
        let publisher = session
            .declare_publisher(r.cmd_vel_key())
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(err)?;
        let mut gid = [0u8; GID_SIZE];
        gid.copy_from_slice(&zid[..GID_SIZE]);
        gid[GID_SIZE - 1] ^= r.id.to_le_bytes()[0];
        gid[GID_SIZE - 2] ^= r.id.to_le_bytes()[1];
        robots.push(RobotState {
            out: CmdOut { robot: r.clone(), publisher, sequence: 0, gid },
            watchdog: Watchdog::default(),
            odom: None,
            hold: None,
        });
    }
    let block = CongestionControl::Block;
    let frame_pub = session.declare_publisher(swarm.key(Key::Frame)).congestion_control(block).await.map_err(err)?;
    let clock_pub = session.declare_publisher(swarm.key(Key::Clock)).congestion_control(block).await.map_err(err)?;
    let _token = session.liveliness().declare_token(swarm.key(Key::AliveWorld)).await.map_err(err)?;
    let mut recorder = Recorder::create(out, scenario, Some(ClockMode::Relay), "stmr-world relay")?;
    let watchdog_ms = args.watchdog_ms.unwrap_or(fleet.watchdog_ms);
    let mut relay = Relay {
        started,
        robots,
        recorder: &mut recorder,
        events: Vec::new(),
        watchdog: watchdog_ms as f64 / 1e3,
        odom_timeout: fleet.odom_timeout_ms as f64 / 1e3,
    };
    let shutdown = shutdown_signal(args.parent_watch);
    tokio::pin!(shutdown);
    // Zero velocity before anything else: robots left moving by an earlier run stop now.
    relay.stop_all().await;

    // Wait for every robot's odometry and every agent.
    let n = fleet.robots.len();
    let ready_by =
        tokio::time::Instant::now() + seconds("--start-timeout", args.start_timeout).map_err(|e| anyhow!(e))?;
    info!(robots = n, swarm = %swarm, out = %out.display(), "relay waiting for odometry and agents");
    let mut interrupted = None;
    let mut monitor = false;
    loop {
        let have_odom = relay.robots.iter().filter(|r| r.odom.is_some()).count();
        let alive = relay.robots.iter().filter(|r| r.watchdog.agent_alive).count();
        if have_odom == n && alive == n && (monitor || !args.wait_monitor) {
            break;
        }
        tokio::select! {
            () = &mut shutdown => { interrupted = Some(0); break; }
            () = tokio::time::sleep_until(ready_by) => {
                let missing: Vec<u32> = relay.robots.iter().filter(|r| r.odom.is_none()).map(|r| r.out.robot.id).collect();
                if !missing.is_empty() {
                    relay.stop_all().await;
                    anyhow::bail!("no odometry from robot(s) {missing:?} within {} s: check their bridges and namespaces", args.start_timeout);
                }
                warn!(alive, expected = n, monitor, "start timeout: running with the agents present");
                break;
            }
            Some(o) = orx.recv() => relay.odometry(o),
            m = rx.recv() => match m {
                Some(Inbound::Agent { agent, up }) => {
                    if let Some(r) = relay.robots.get_mut(agent as usize) { r.watchdog.agent_alive = up; }
                }
                Some(Inbound::Monitor { up }) => monitor = up,
                Some(_) => {}
                None => anyhow::bail!("inbound channel closed"),
            },
        }
    }

    let ticks = scenario.ticks();
    let dt = scenario.dt;
    let period = seconds("dt", dt).map_err(|e| anyhow!(e))?;
    let mut interval = tokio::time::interval(period);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut k: u64 = 0;
    let mut frame: Option<PoseFrame> = None;
    let mut published = Instant::now();
    let mut forwarded: BTreeMap<AgentId, VelocityCommand> = BTreeMap::new();
    let mut reports: BTreeMap<AgentId, AttentionReport> = BTreeMap::new();
    let mut latencies: Vec<f64> = Vec::new();
    let (mut missed, mut late) = (0u64, 0u64);
    let mut loop_error: Option<anyhow::Error> = None;
    if interrupted.is_none() {
        interval.tick().await;
        loop {
            tokio::select! {
                () = &mut shutdown => { interrupted = Some(k); break; }
                scheduled = interval.tick() => {
                    if tokio::time::Instant::now().saturating_duration_since(scheduled) > period {
                        late += 1;
                    }
                    // Record the tick whose commands were collected, then publish the next one.
                    if let Some(f) = frame.take() {
                        let cmds: Vec<VelocityCommand> = forwarded.values().filter(|c| c.tick == k).copied().collect();
                        let reps: Vec<AttentionReport> = reports.values().filter(|r| r.tick == k).cloned().collect();
                        missed += (f.poses.len() - cmds.len().min(f.poses.len())) as u64;
                        if let Err(e) = relay.recorder.record(&f, k as f64 * dt, &cmds, &reps) {
                            loop_error = Some(e.into());
                            break;
                        }
                        if k >= ticks {
                            break;
                        }
                        k += 1;
                    }
                    relay.watch(k).await;
                    let f = relay.frame(k, k as f64 * dt);
                    let clock = ClockTick { tick: k, stamp: f.stamp, dt, mode: ClockMode::Relay, ticks: Some(ticks), finished: false };
                    let sent = async {
                        clock_pub.put(encode(&clock)?).await.map_err(|e| anyhow!("publishing clock: {e}"))?;
                        frame_pub.put(encode(&f)?).await.map_err(|e| anyhow!("publishing frame: {e}"))
                    };
                    if let Err(e) = sent.await {
                        loop_error = Some(e);
                        break;
                    }
                    published = Instant::now();
                    frame = Some(f);
                }
                Some(o) = orx.recv() => relay.odometry(o),
                m = rx.recv() => match m {
                    None => { loop_error = Some(anyhow!("inbound channel closed")); break; }
                    Some(Inbound::Cmd { cmd, at }) => {
                        let i = cmd.agent as usize;
                        let Some(r) = relay.robots.get_mut(i) else { continue };
                        // Older than the last one forwarded, or decided on a frame older than the
                        // watchdog limit (an agent catching up after a stall): not worth driving on.
                        let behind = k.saturating_sub(cmd.tick) as f64 * dt;
                        if forwarded.get(&cmd.agent).is_some_and(|c| cmd.tick < c.tick) || behind > relay.watchdog {
                            dropped(&drops, "cmd", "stale", &format!("agent {} tick {} at tick {k}", cmd.agent, cmd.tick));
                            continue;
                        }
                        r.watchdog.last_cmd = Some(at.saturating_duration_since(started).as_secs_f64());
                        let now = relay.now();
                        if relay.robots[i].watchdog.check(now, relay.watchdog, relay.odom_timeout).is_ok() {
                            // A held robot is released by the command that moves it again, so the
                            // record says so before the robot moves.
                            if let Some((h, told)) = relay.robots[i].hold.take()
                                && told
                            {
                                let id = relay.robots[i].out.robot.id;
                                relay.event(k, id, "resumed", format!("was held ({})", h.kind()));
                            }
                            let (v, omega) = saturate(&relay.robots[i].out.robot, cmd.v, cmd.omega);
                            if let Err(e) = relay.robots[i].out.send(v, omega).await {
                                warn!(error = %e, "could not forward a command");
                            }
                            if cmd.tick == k {
                                latencies.push(published.elapsed().as_secs_f64() * 1e3);
                            }
                            forwarded.insert(cmd.agent, VelocityCommand { v, omega, ..cmd });
                        }
                    }
                    Some(Inbound::Attention(a)) => {
                        if reports.get(&a.agent).is_none_or(|r| a.tick >= r.tick) {
                            reports.insert(a.agent, a);
                        }
                    }
                    Some(Inbound::Agent { agent, up }) => {
                        let i = agent as usize;
                        if let Some(r) = relay.robots.get_mut(i) {
                            r.watchdog.agent_alive = up;
                            if !up {
                                // Stop it now rather than at the next watchdog check.
                                r.watchdog.last_cmd = None;
                                r.hold = Some((Hold::NoAgent, true));
                                relay.event(k, agent, "lost", "liveliness token gone; stopped".into());
                                relay.stop(i).await;
                            }
                        }
                    }
                    Some(Inbound::Monitor { .. }) => {}
                },
            }
        }
    }

    // Whatever ended the run: every robot gets zero velocity first (twice: it costs nothing, and
    // a robot that misses one sample would otherwise keep its last command).
    relay.stop_all().await;
    relay.stop_all().await;
    // Every process's drop counters, asked for before the final clock lets the agents go; the
    // relay's own are taken last, so they include bad replies.
    let mut drops_by = collect_drops(session, swarm, scenario.agents, DROPS_TIMEOUT, &drops).await;
    drops_by.insert("world".to_owned(), drops.snapshot().by_reason());
    let finished =
        ClockTick { tick: k, stamp: k as f64 * dt, dt, mode: ClockMode::Relay, ticks: Some(ticks), finished: true };
    if let Ok(bytes) = encode(&finished)
        && let Err(e) = clock_pub.put(bytes).await
    {
        warn!(error = %e, "could not publish the final clock");
    }
    let events = std::mem::take(&mut relay.events);
    drop(relay);
    let latency = Latency::from_samples(latencies, missed, late);
    let dropped_total = drops_by.values().flat_map(BTreeMap::values).sum();
    let runtime =
        RuntimeSummary { mode: ClockMode::Relay, events, drops: drops_by, dropped_total, latency: Some(latency) };
    let summary = recorder.finish(scenario, started.elapsed().as_secs_f64(), Some(runtime))?;
    info!(ticks = summary.ticks, drops = dropped_total, "relay finished; every robot was sent zero velocity");
    if let Some(e) = loop_error {
        return Err(e);
    }
    if let Some(k) = interrupted {
        anyhow::bail!(
            "interrupted at tick {k} (every robot was sent zero velocity; the run directory is complete up to it)"
        );
    }
    Ok(())
}
