//! The Turtlebot relay's model (no I/O): odometry of a robot into the agents' raw pose in the
//! arena frame, an agent's command into the CDR the robot takes, and the watchdog that decides
//! when a robot must be stopped. The `stmr-world relay` process only moves bytes.

use std::collections::{BTreeMap, BTreeSet};

use stmr_config::fleet::{CmdVelType, Fleet, KeyMapping, Robot};
use stmr_proto::{AgentId, Pose};
use stmr_ros2::{Header, Odometry, RosError, Time, Twist, TwistStamped};

/// The agent's raw pose at `tick` from the robot's odometry, in the arena frame. `v` and `omega`
/// are the measured body velocity (forward speed and turn rate), as the odometry reports it.
#[must_use]
pub fn arena_pose(robot: &Robot, odom: &Odometry, agent: AgentId, tick: u64, stamp: f64) -> Pose {
    let p = &odom.pose.pose;
    let (x, y, theta) = robot.offset.to_arena(p.position.x, p.position.y, p.orientation.yaw());
    let t = &odom.twist.twist;
    Pose { agent, tick, stamp, x, y, theta, v: t.linear.x, omega: t.angular.z }
}

/// The command saturated at the robot's limits: [`stmr_config::scenario::Limits::saturate`] of
/// `robot.limits` (kept for the relay binary; new code calls that directly).
#[must_use]
pub fn saturate(robot: &Robot, v: f64, omega: f64) -> (f64, f64) {
    robot.limits.saturate(v, omega)
}

/// The CDR payload of a velocity command for `robot` (Twist or TwistStamped, stamped `stamp`
/// seconds since the Unix epoch), already saturated by the caller.
pub fn cmd_vel_payload(robot: &Robot, v: f64, omega: f64, stamp: f64) -> Result<Vec<u8>, RosError> {
    let twist = Twist::planar(v, omega);
    match robot.cmd_vel {
        CmdVelType::Twist => stmr_ros2::encode_cdr(&twist),
        CmdVelType::TwistStamped => stmr_ros2::encode_cdr(&TwistStamped {
            header: Header { stamp: Time::from_secs_f64(stamp), frame_id: "base_link".into() },
            twist,
        }),
    }
}

/// Decode a `cmd_vel` payload of the robot's type into (v, ω) (used by `fake-robots`).
pub fn decode_cmd_vel(robot: &Robot, bytes: &[u8]) -> Result<(f64, f64), RosError> {
    let t = match robot.cmd_vel {
        CmdVelType::Twist => stmr_ros2::decode_cdr::<Twist>(bytes)?,
        CmdVelType::TwistStamped => stmr_ros2::decode_cdr::<TwistStamped>(bytes)?.twist,
    };
    Ok((t.linear.x, t.angular.z))
}

/// Key → robot index, for both mappings (rmw_zenoh keys are matched without their hash).
#[derive(Debug, Clone, Default)]
pub struct OdomRoutes {
    exact: BTreeMap<String, usize>,
    unhashed: BTreeMap<String, usize>,
}

impl OdomRoutes {
    #[must_use]
    pub fn new(fleet: &Fleet) -> Self {
        let mut r = Self::default();
        for (i, robot) in fleet.robots.iter().enumerate() {
            match robot.mapping {
                KeyMapping::Ros2dds => r.exact.insert(robot.odom_key(), i),
                KeyMapping::RmwZenoh => {
                    let sub = robot.odom_subscription();
                    r.unhashed.insert(sub.trim_end_matches("/*").to_owned(), i)
                }
            };
        }
        r
    }

    /// The index (in `fleet.robots`) of the robot whose odometry arrives on `key`.
    #[must_use]
    pub fn robot(&self, key: &str) -> Option<usize> {
        self.exact.get(key).copied().or_else(|| key.rsplit_once('/').and_then(|(k, _)| self.unhashed.get(k).copied()))
    }

    /// Subscriptions that hear every robot of the fleet, and odometry of robots it does not
    /// know (counted as `odom/unknown-namespace`).
    #[must_use]
    pub fn subscriptions(fleet: &Fleet) -> BTreeSet<String> {
        fleet
            .robots
            .iter()
            .map(|r| match r.mapping {
                KeyMapping::Ros2dds => format!("**/{}", r.odom_topic),
                KeyMapping::RmwZenoh => {
                    format!("{}/**/{}/{}/*", r.domain_id, r.odom_topic, stmr_ros2::ODOMETRY_DDS)
                }
            })
            .collect()
    }
}

/// Why a robot is held still.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// Its agent never sent a command, or its liveliness token is gone.
    NoAgent,
    /// Its agent's last command is older than the watchdog limit.
    AgentSilent,
    /// Its odometry never came, or is older than the odometry timeout.
    OdometryStale,
}

impl Hold {
    /// Event kind for the run log.
    #[must_use]
    pub fn kind(self) -> &'static str {
        match self {
            Self::NoAgent => "lost",
            Self::AgentSilent => "watchdog",
            Self::OdometryStale => "odometry-lost",
        }
    }
}

/// One robot's watchdog: times are seconds on any monotonic clock.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Watchdog {
    /// When the last command of its agent arrived.
    pub last_cmd: Option<f64>,
    /// When the last valid odometry arrived.
    pub last_odom: Option<f64>,
    /// Agent liveliness token present.
    pub agent_alive: bool,
}

impl Watchdog {
    /// Whether the robot may move at `now`, or why not. A robot `held` for its odometry is
    /// released only by odometry within half the timeout: odometry that lags about as much as
    /// the limit (a link that barely keeps up) holds it, instead of stopping and starting it
    /// every few samples.
    pub fn check(&self, now: f64, watchdog: f64, odom_timeout: f64, held: Option<Hold>) -> Result<(), Hold> {
        let odom_limit = if held == Some(Hold::OdometryStale) { odom_timeout / 2.0 } else { odom_timeout };
        match self.last_odom {
            Some(t) if now - t <= odom_limit => {}
            _ => return Err(Hold::OdometryStale),
        }
        if !self.agent_alive {
            return Err(Hold::NoAgent);
        }
        match self.last_cmd {
            Some(t) if now - t <= watchdog => Ok(()),
            Some(_) => Err(Hold::AgentSilent),
            None => Err(Hold::NoAgent),
        }
    }
}

/// How late each of a robot's odometry samples is, without synchronised clocks: the offset
/// between its arrival (the relay's clock) and its header stamp (the robot's clock) is the
/// clocks' difference plus the sample's delay; the smallest offset of the last 10–20 s stands
/// for the clocks' difference alone, so each sample's age is its offset above that minimum.
/// A backlog on a throttled link (samples that arrive in bursts, seconds after they were taken)
/// is seen as the age it is, where the silence between arrivals alone would call it fresh.
///
/// Robots whose stamps do not advance (a sim time that stands still, zeros) get age 0: only the
/// silence counts for them. A sample older than the newest taken is out of order and refused,
/// unless [`OdomClock::RESYNC`] in a row are: then the robot's clock stepped back (an NTP step on
/// a Pi without a real-time clock, a restarted bringup) and the estimate starts afresh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OdomClock {
    /// Newest stamp taken (robot clock, s).
    newest: Option<f64>,
    /// Consecutive samples older than `newest`.
    behind: u32,
    /// Start (relay clock) and minimum offset of the current window, and the previous window's.
    window: Option<(f64, f64)>,
    previous: Option<f64>,
}

/// What [`OdomClock::observe`] makes of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OdomAge {
    /// Take it: it is `age` seconds later than the robot's fastest recent samples.
    Take { age: f64 },
    /// Older than a sample already taken: drop it.
    OutOfOrder,
}

impl OdomClock {
    /// Length of one window of the minimum (s): the minimum spans the last one to two.
    pub const WINDOW: f64 = 10.0;
    /// Out-of-order samples in a row taken as a clock that stepped back.
    pub const RESYNC: u32 = 3;

    /// A sample stamped `stamp` (robot clock, s) that arrived at `arrival` (relay clock, s).
    pub fn observe(&mut self, stamp: f64, arrival: f64) -> OdomAge {
        let Some(newest) = self.newest else {
            return self.restart(stamp, arrival);
        };
        if stamp < newest {
            self.behind += 1;
            if self.behind < Self::RESYNC {
                return OdomAge::OutOfOrder;
            }
            return self.restart(stamp, arrival);
        }
        self.behind = 0;
        if stamp == newest {
            // Stamps that stand still say nothing about delay.
            return OdomAge::Take { age: 0.0 };
        }
        self.newest = Some(stamp);
        let offset = arrival - stamp;
        let (start, min) = self.window.unwrap_or((arrival, offset));
        let (start, min) = if arrival - start > Self::WINDOW {
            self.previous = Some(min);
            (arrival, offset)
        } else {
            (start, min.min(offset))
        };
        self.window = Some((start, min));
        let floor = self.previous.map_or(min, |p| p.min(min));
        OdomAge::Take { age: (offset - floor).max(0.0) }
    }

    fn restart(&mut self, stamp: f64, arrival: f64) -> OdomAge {
        *self = Self { newest: Some(stamp), window: Some((arrival, arrival - stamp)), ..Self::default() };
        OdomAge::Take { age: 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stmr_config::fleet::Fleet;
    use stmr_ros2::{Quaternion, Vector3};

    fn fleet() -> Fleet {
        let text = "router = \"tcp/127.0.0.1:7447\"\nscenario = \"x\"\n[[robots]]\nid = 0\nnamespace = \"tb0\"\noffset = { x = 1.0, y = 2.0, theta = 1.5707963267948966 }\nlimits = { v_max = 0.2, omega_max = 1.0 }\n[[robots]]\nid = 1\nnamespace = \"tb1\"\ncmd_vel = \"twist-stamped\"\n";
        Fleet::from_toml_str(text, "f.toml").unwrap()
    }

    /// Samples at 20 Hz on a robot clock 1000 s ahead of the relay's, each delayed by `delay(i)`.
    fn feed(clock: &mut OdomClock, from: usize, to: usize, delay: impl Fn(usize) -> f64) -> Vec<OdomAge> {
        (from..to)
            .map(|i| {
                let taken = i as f64 * 0.05;
                clock.observe(taken + 1000.0, taken + delay(i))
            })
            .collect()
    }

    fn ages(v: &[OdomAge]) -> Vec<f64> {
        v.iter()
            .map(|a| match a {
                OdomAge::Take { age } => *age,
                OdomAge::OutOfOrder => f64::NAN,
            })
            .collect()
    }

    #[test]
    fn a_backlog_is_seen_as_the_delay_it_is_whatever_the_clocks_offset() {
        let mut c = OdomClock::default();
        // 5 s at a steady 20 ms: age 0, whatever the (unknown) clock offset of 1000 s.
        let steady = ages(&feed(&mut c, 0, 100, |_| 0.02));
        assert!(steady.iter().all(|a| a.abs() < 1e-9), "{steady:?}");
        // Then a throttled link: the delay grows by 30 ms a sample for 2 s.
        let backlog = ages(&feed(&mut c, 100, 140, |i| 0.02 + 0.03 * (i - 99) as f64));
        for (j, a) in backlog.iter().enumerate() {
            assert!((a - 0.03 * (j + 1) as f64).abs() < 1e-9, "sample {j}: age {a}");
        }
        // Healed: fresh again at once.
        let healed = ages(&feed(&mut c, 140, 160, |_| 0.02));
        assert!(healed.iter().all(|a| a.abs() < 1e-9), "{healed:?}");
    }

    #[test]
    fn the_minimum_forgets_a_path_that_got_slower_for_good_after_one_to_two_windows() {
        let mut c = OdomClock::default();
        let _ = feed(&mut c, 0, 100, |_| 0.0);
        // From 5 s on the path is 0.3 s slower for good (another route): late at first…
        let slower = ages(&feed(&mut c, 100, 700, |_| 0.3));
        assert!((slower[0] - 0.3).abs() < 1e-9);
        // …and fresh again once the fast samples have left both windows (by 20 s + one window).
        let settled = slower.iter().position(|a| a.abs() < 1e-9).expect("never settled");
        let t = (100 + settled) as f64 * 0.05;
        assert!(t > OdomClock::WINDOW && t <= 2.0 * OdomClock::WINDOW + 0.05, "settled at {t} s");
    }

    #[test]
    fn out_of_order_samples_are_refused_and_a_clock_stepped_back_is_followed() {
        let mut c = OdomClock::default();
        let _ = feed(&mut c, 0, 40, |_| 0.01);
        // One late straggler from the past: refused.
        assert_eq!(c.observe(1000.5, 2.1), OdomAge::OutOfOrder);
        let _ = feed(&mut c, 42, 44, |_| 0.01);
        // The robot's clock steps back 60 s: two refused, then followed from the third, age 0.
        let stepped: Vec<OdomAge> =
            (44..50).map(|i| c.observe(i as f64 * 0.05 + 940.0, i as f64 * 0.05 + 0.01)).collect();
        assert_eq!(&stepped[..2], &[OdomAge::OutOfOrder, OdomAge::OutOfOrder]);
        assert!(stepped[2..].iter().all(|a| *a == OdomAge::Take { age: 0.0 }), "{stepped:?}");
    }

    #[test]
    fn stamps_that_stand_still_leave_only_the_silence_to_judge() {
        let mut c = OdomClock::default();
        for i in 0..50 {
            assert_eq!(c.observe(0.0, f64::from(i) * 0.05 + 3.0), OdomAge::Take { age: 0.0 });
        }
    }

    #[test]
    fn odometry_is_mapped_into_the_arena() {
        let f = fleet();
        let mut o = Odometry::default();
        o.pose.pose.position = Vector3 { x: 1.0, y: 0.0, z: 0.0 };
        o.pose.pose.orientation = Quaternion::from_yaw(0.5);
        o.twist.twist = Twist::planar(0.1, 0.2);
        let p = arena_pose(&f.robots[0], &o, 0, 3, 0.15);
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 3.0).abs() < 1e-12, "{p:?}");
        assert!((p.theta - (0.5 + std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert_eq!((p.v, p.omega, p.tick, p.agent), (0.1, 0.2, 3, 0));
    }

    #[test]
    fn commands_are_saturated_and_typed() {
        let f = fleet();
        assert_eq!(saturate(&f.robots[0], 1.0, -5.0), (0.2, -1.0));
        assert_eq!(saturate(&f.robots[1], f64::NAN, 1.0), (0.0, 1.0));
        for r in &f.robots {
            let b = cmd_vel_payload(r, 0.1, -0.4, 1.7e9).unwrap();
            assert_eq!(decode_cmd_vel(r, &b).unwrap(), (0.1, -0.4));
        }
        let twist = cmd_vel_payload(&f.robots[0], 0.1, 0.0, 0.0).unwrap();
        assert_eq!(twist.len(), 52);
        assert!(decode_cmd_vel(&f.robots[1], &twist).is_err(), "a Twist is not a TwistStamped");
    }

    #[test]
    fn odometry_keys_route_to_their_robot_and_nothing_else() {
        let text = "router = \"tcp/127.0.0.1:7447\"\nscenario = \"x\"\n[[robots]]\nid = 0\nnamespace = \"tb0\"\n[[robots]]\nid = 1\nnamespace = \"/lab/tb1\"\nmapping = \"rmw-zenoh\"\ndomain_id = 3\n[[robots]]\nid = 2\nnamespace = \"\"\n";
        let f = Fleet::from_toml_str(text, "f.toml").unwrap();
        let r = OdomRoutes::new(&f);
        assert_eq!(r.robot("tb0/odom"), Some(0));
        assert_eq!(r.robot("odom"), Some(2));
        assert_eq!(r.robot("3/lab/tb1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_abc"), Some(1));
        assert_eq!(r.robot(&f.robots[1].odom_key()), Some(1));
        for unknown in
            ["tb9/odom", "tb0/odom/x", "0/lab/tb1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_abc", "lab/tb1/odom"]
        {
            assert_eq!(r.robot(unknown), None, "{unknown}");
        }
        let subs: Vec<String> = OdomRoutes::subscriptions(&f).into_iter().collect();
        assert_eq!(subs, vec!["**/odom".to_owned(), "3/**/odom/nav_msgs::msg::dds_::Odometry_/*".to_owned()]);
    }

    #[test]
    fn watchdog_holds_for_each_reason() {
        let mut w = Watchdog::default();
        assert_eq!(w.check(0.0, 0.5, 0.5, None), Err(Hold::OdometryStale));
        w.last_odom = Some(0.0);
        assert_eq!(w.check(0.1, 0.5, 0.5, None), Err(Hold::NoAgent));
        w.agent_alive = true;
        assert_eq!(w.check(0.1, 0.5, 0.5, None), Err(Hold::NoAgent));
        w.last_cmd = Some(0.1);
        assert_eq!(w.check(0.4, 0.5, 0.5, None), Ok(()));
        assert_eq!(w.check(0.7, 0.5, 0.5, None), Err(Hold::OdometryStale));
        w.last_odom = Some(0.7);
        assert_eq!(w.check(0.7, 0.5, 0.5, None), Err(Hold::AgentSilent));
        w.agent_alive = false;
        assert_eq!(w.check(0.7, 0.5, 0.5, None), Err(Hold::NoAgent));
    }

    #[test]
    fn a_robot_held_for_its_odometry_needs_fresher_odometry_to_move_again() {
        let w = Watchdog { last_cmd: Some(1.0), last_odom: Some(0.6), agent_alive: true };
        // 0.4 s old odometry: fine for a moving robot, not fresh enough to release a held one.
        assert_eq!(w.check(1.0, 0.5, 0.5, None), Ok(()));
        assert_eq!(w.check(1.0, 0.5, 0.5, Some(Hold::OdometryStale)), Err(Hold::OdometryStale));
        assert_eq!(w.check(0.85, 0.5, 0.5, Some(Hold::OdometryStale)), Ok(()));
        // Other holds end as soon as their cause does.
        assert_eq!(w.check(1.0, 0.5, 0.5, Some(Hold::AgentSilent)), Ok(()));
    }
}
