//! Real robots: every robot's odometry is kept as its latest; each tick's frame samples the
//! latest odometry of every robot into the arena frame, exactly as the simulated world publishes
//! its frames, so unmodified agents steer real robots. Commands are forwarded to the robots as
//! they arrive (saturated, CDR `Twist` or `TwistStamped`); a robot whose agent falls silent,
//! leaves, or whose odometry stops is sent zero velocity every tick until it recovers; and when
//! the run ends, for whatever reason, every robot is sent zero velocity.

use std::future::Future;
use std::pin::Pin;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use stmr_config::Scenario;
use stmr_config::fleet::{Fleet, KeyMapping, Robot};
use stmr_net::{NetError, ZenohContext};
use stmr_proto::drops::SharedDrops;
use stmr_proto::{AgentId, Pose, PoseFrame, VelocityCommand};
use stmr_ros2::{GID_SIZE, Odometry, RmwAttachment, publisher_gid};
use tokio::sync::mpsc::Receiver;
use tracing::warn;
use zenoh::Session;
use zenoh::qos::CongestionControl;

use super::inbound::{Inbound, dropped};
use super::realtime::Backend;
use super::{Events, RunError};
use crate::odometry::{Hold, OdomAge, OdomClock, Watchdog, arena_pose, cmd_vel_payload, saturate};

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// A robot's `cmd_vel` publisher (with rmw_zenoh's attachment when it needs one).
struct CmdOut {
    robot: Robot,
    publisher: zenoh::pubsub::Publisher<'static>,
    sequence: i64,
    gid: [u8; GID_SIZE],
}

impl CmdOut {
    /// Publish (v, ω), already saturated. Errors are logged by the caller.
    async fn send(&mut self, v: f64, omega: f64) -> Result<(), String> {
        let stamp = unix_now();
        let bytes = cmd_vel_payload(&self.robot, v, omega, stamp).map_err(|e| e.to_string())?;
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
        put.await.map_err(|e| format!("publishing cmd_vel of robot {}: {e}", self.robot.id))
    }
}

/// Per-robot state of the relay.
struct RobotState {
    out: CmdOut,
    watchdog: Watchdog,
    odom: Option<Box<Odometry>>,
    /// How late its odometry arrives.
    clock: OdomClock,
    /// Whether its odometry was last seen late (reported once per episode).
    late: bool,
    /// Reported lost and not moved since: a further departure of its token is no new loss.
    lost: bool,
    /// Why it is held, when it is, and whether that hold was reported (the wait for a first
    /// command, at the start of every run, is not).
    hold: Option<(Hold, bool)>,
}

/// The robots of a fleet, as the real-time loop's [`Backend`].
pub(super) struct Relay {
    started: Instant,
    robots: Vec<RobotState>,
    /// Agent silence limit (s).
    watchdog: f64,
    /// Odometry silence limit (s).
    odom_timeout: f64,
    dt: f64,
    /// The last command forwarded to each robot (saturated), by agent.
    forwarded: std::collections::BTreeMap<AgentId, VelocityCommand>,
    /// Robots in the frame last published.
    posed: usize,
    start_timeout: Duration,
    drops: SharedDrops,
}

impl Relay {
    /// One `cmd_vel` publisher per robot of `fleet`; every robot is sent zero velocity at once,
    /// so robots left moving by an earlier run stop now.
    pub async fn new(
        session: &Session,
        fleet: &Fleet,
        watchdog: Duration,
        start_timeout: Duration,
        started: Instant,
        drops: SharedDrops,
    ) -> Result<Self, NetError> {
        let zid = session.zid().to_le_bytes();
        let mut robots = Vec::new();
        for r in &fleet.robots {
            let publisher = session
                .declare_publisher(r.cmd_vel_key())
                .congestion_control(CongestionControl::Block)
                .await
                .context(&format!("declaring the cmd_vel publisher of robot {}", r.id))?;
            robots.push(RobotState {
                out: CmdOut { robot: r.clone(), publisher, sequence: 0, gid: publisher_gid(zid, r.id) },
                watchdog: Watchdog::default(),
                odom: None,
                clock: OdomClock::default(),
                late: false,
                lost: false,
                hold: None,
            });
        }
        let mut relay = Self {
            started,
            robots,
            watchdog: watchdog.as_secs_f64(),
            odom_timeout: fleet.odom_timeout_ms as f64 / 1e3,
            dt: 0.0,
            forwarded: std::collections::BTreeMap::new(),
            posed: 0,
            start_timeout,
            drops,
        };
        relay.stop_all().await;
        Ok(relay)
    }

    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Zero velocity to robot `i` (logged, never fatal: the other robots still need theirs).
    async fn stop(&mut self, i: usize) {
        if let Err(e) = self.robots[i].out.send(0.0, 0.0).await {
            warn!(error = %e, "could not send zero velocity");
        }
    }

    /// Check every robot's watchdog at tick `k`: held robots get zero velocity (every tick, so a
    /// lost sample cannot leave one moving), and entering a hold is an event.
    async fn watch(&mut self, k: u64, events: &mut Events) {
        let now = self.now();
        for i in 0..self.robots.len() {
            let w = &self.robots[i].watchdog;
            let held = self.robots[i].hold.map(|(h, _)| h);
            let (check, never_commanded) = (w.check(now, self.watchdog, self.odom_timeout, held), w.last_cmd.is_none());
            match check {
                Ok(()) => {
                    if let Some((h, true)) = self.robots[i].hold.take() {
                        let id = self.robots[i].out.robot.id;
                        events.push(k, id, "resumed", format!("was held ({})", h.kind()));
                        self.robots[i].lost = false;
                    }
                }
                Err(h) => {
                    let was = self.robots[i].hold;
                    // Never having commanded it yet is no event: that is how every run starts.
                    let quiet = never_commanded && h == Hold::NoAgent && was.is_none_or(|(_, told)| !told);
                    // Its agent reported lost and not back since: holding it for that again (after
                    // a hold for its odometry in between) is no new loss.
                    let lost_again = h == Hold::NoAgent && self.robots[i].lost;
                    let announce = !quiet && !lost_again && was.is_none_or(|(w, _)| w != h);
                    self.robots[i].hold =
                        Some((h, announce || lost_again || was.is_some_and(|(w, told)| w == h && told)));
                    if announce && h == Hold::NoAgent {
                        self.robots[i].lost = true;
                    }
                    if announce {
                        let id = self.robots[i].out.robot.id;
                        let detail = match h {
                            Hold::AgentSilent => {
                                format!("no command for {} ms; stopped", (self.watchdog * 1e3).round())
                            }
                            Hold::OdometryStale => format!(
                                "no odometry taken in the last {} ms has arrived; stopped",
                                (self.odom_timeout * 1e3).round()
                            ),
                            Hold::NoAgent => "agent gone; stopped".to_owned(),
                        };
                        events.push(k, id, h.kind(), detail);
                    }
                    self.stop(i).await;
                }
            }
        }
    }

    /// The frame of tick `k`: the latest odometry of every robot that has sent any, in the arena
    /// frame; a robot whose odometry is stale stands where it was last seen, with zero velocity.
    fn frame(&mut self, k: u64) -> PoseFrame {
        let now = self.now();
        let stamp = k as f64 * self.dt;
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
        self.posed = poses.len();
        PoseFrame { tick: k, stamp, poses }
    }
}

impl Backend for Relay {
    /// Wait for every robot's odometry and every agent (and the monitor, with `wait_monitor`).
    async fn assemble<S: Future<Output = ()>>(
        &mut self,
        scenario: &Scenario,
        rx: &mut Receiver<Inbound>,
        _events: &mut Events,
        ready_by: tokio::time::Instant,
        wait_monitor: bool,
        shutdown: &mut Pin<&mut S>,
    ) -> Result<bool, RunError> {
        self.dt = scenario.dt;
        let n = self.robots.len();
        let mut monitor = false;
        let mut note = tokio::time::Instant::now() + super::sim::NOTE_EVERY;
        loop {
            let have_odom = self.robots.iter().filter(|r| r.odom.is_some()).count();
            let alive = self.robots.iter().filter(|r| r.watchdog.agent_alive).count();
            if have_odom == n && alive == n && (monitor || !wait_monitor) {
                return Ok(true);
            }
            tokio::select! {
                () = &mut *shutdown => return Ok(false),
                () = tokio::time::sleep_until(note), if note < ready_by => {
                    note += super::sim::NOTE_EVERY;
                    let no_odom: Vec<AgentId> =
                        self.robots.iter().filter(|r| r.odom.is_none()).map(|r| r.out.robot.id).collect();
                    let no_agent: Vec<AgentId> =
                        self.robots.iter().filter(|r| !r.watchdog.agent_alive).map(|r| r.out.robot.id).collect();
                    tracing::info!(
                        "still waiting before tick 0: odometry of robots {}, agents {}{}",
                        super::sim::short_list(&no_odom),
                        super::sim::short_list(&no_agent),
                        if wait_monitor && !monitor { ", a monitor" } else { "" }
                    );
                }
                () = tokio::time::sleep_until(ready_by) => {
                    let missing: Vec<u32> =
                        self.robots.iter().filter(|r| r.odom.is_none()).map(|r| r.out.robot.id).collect();
                    if !missing.is_empty() {
                        return Err(RunError::NoOdometry { robots: missing, timeout_s: self.start_timeout.as_secs_f64() });
                    }
                    if alive == 0 {
                        // No robot would move: a wrong --swarm looks like that, and is no run.
                        return Err(RunError::NoAgents { expected: n as u32, timeout_s: self.start_timeout.as_secs_f64() });
                    }
                    warn!(alive, expected = n, monitor, "start timeout: running with the agents present");
                    return Ok(true);
                }
                m = rx.recv() => match m {
                    Some(Inbound::Agent { agent, up }) => {
                        if let Some(r) = self.robots.get_mut(agent as usize) {
                            r.watchdog.agent_alive = up;
                        }
                    }
                    Some(Inbound::Monitor { up }) => monitor = up,
                    Some(Inbound::Odometry { robot, odom, at }) => self.odometry(robot, odom, at),
                    Some(_) => {}
                    None => return Err(RunError::ChannelClosed),
                },
            }
        }
    }

    async fn start(&mut self, events: &mut Events) -> PoseFrame {
        self.watch(0, events).await;
        self.frame(0)
    }

    async fn command(
        &mut self,
        k: u64,
        cmd: VelocityCommand,
        at: Instant,
        events: &mut Events,
        drops: &SharedDrops,
    ) -> bool {
        let i = cmd.agent as usize;
        if i >= self.robots.len() {
            return false;
        }
        // Older than the last one forwarded, or decided on a frame older than the watchdog
        // limit (an agent catching up after a stall): not worth driving on.
        let behind = k.saturating_sub(cmd.tick) as f64 * self.dt;
        if self.forwarded.get(&cmd.agent).is_some_and(|c| cmd.tick < c.tick) || behind > self.watchdog {
            dropped(drops, "cmd", "stale", &format!("agent {} tick {} at tick {k}", cmd.agent, cmd.tick));
            return false;
        }
        self.robots[i].watchdog.last_cmd = Some(at.saturating_duration_since(self.started).as_secs_f64());
        let now = self.now();
        let held = self.robots[i].hold.map(|(h, _)| h);
        if self.robots[i].watchdog.check(now, self.watchdog, self.odom_timeout, held).is_err() {
            return false;
        }
        // A held robot is released by the command that moves it again, so the record says so
        // before the robot moves.
        if let Some((h, told)) = self.robots[i].hold.take()
            && told
        {
            let id = self.robots[i].out.robot.id;
            events.push(k, id, "resumed", format!("was held ({})", h.kind()));
            self.robots[i].lost = false;
        }
        let (v, omega) = saturate(&self.robots[i].out.robot, cmd.v, cmd.omega);
        if let Err(e) = self.robots[i].out.send(v, omega).await {
            warn!(error = %e, "could not forward a command");
        }
        self.forwarded.insert(cmd.agent, VelocityCommand { v, omega, ..cmd });
        true
    }

    async fn presence(&mut self, k: u64, agent: AgentId, up: bool, events: &mut Events) {
        let i = agent as usize;
        if let Some(r) = self.robots.get_mut(i) {
            r.watchdog.agent_alive = up;
            if !up {
                // Stop it now rather than at the next watchdog check. A token that goes again
                // before its robot has moved since the last loss (a restarted router replays
                // every token: back, gone, back) is no new event.
                r.watchdog.last_cmd = None;
                r.hold = Some((Hold::NoAgent, true));
                if !std::mem::replace(&mut r.lost, true) {
                    events.push(k, agent, "lost", "liveliness token gone; stopped");
                }
                self.stop(i).await;
            }
        }
    }

    /// A robot's odometry sample: fresh as of when it was taken, not when it arrived (a
    /// sample that queued on a throttled link for a second is a second old), so the
    /// odometry timeout holds the robot whether its odometry stops or only lags.
    fn odometry(&mut self, robot: usize, odom: Box<Odometry>, at: Instant) {
        let t = at.saturating_duration_since(self.started).as_secs_f64();
        let timeout = self.odom_timeout;
        let Some(r) = self.robots.get_mut(robot) else { return };
        match r.clock.observe(odom.header.stamp.as_secs_f64(), t) {
            OdomAge::OutOfOrder => {
                let detail = format!("robot {} stamp {:.3} s", r.out.robot.id, odom.header.stamp.as_secs_f64());
                dropped(&self.drops, "odom", "out-of-order", &detail);
            }
            OdomAge::Take { age } => {
                let late = age > timeout;
                if late && !r.late {
                    warn!(
                        robot = r.out.robot.id,
                        age_ms = (age * 1e3).round(),
                        "odometry arrives late; its robot is held"
                    );
                }
                r.late = late;
                r.watchdog.last_odom = Some(t - age);
                r.odom = Some(odom);
            }
        }
    }

    fn close(&mut self, k: u64, _events: &mut Events) -> (Vec<VelocityCommand>, u64) {
        let cmds: Vec<VelocityCommand> = self.forwarded.values().filter(|c| c.tick == k).copied().collect();
        let missed = (self.posed - cmds.len().min(self.posed)) as u64;
        (cmds, missed)
    }

    async fn advance(&mut self, k: u64, _applied: &[VelocityCommand], events: &mut Events) -> PoseFrame {
        self.watch(k + 1, events).await;
        self.frame(k + 1)
    }

    /// Zero velocity to every robot, twice: it costs nothing, and a robot that misses one sample
    /// would otherwise keep its last command.
    async fn stop_all(&mut self) {
        for _ in 0..2 {
            for i in 0..self.robots.len() {
                self.stop(i).await;
            }
        }
    }
}
