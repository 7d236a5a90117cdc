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
    /// Whether the robot may move at `now`, or why not.
    pub fn check(&self, now: f64, watchdog: f64, odom_timeout: f64) -> Result<(), Hold> {
        match self.last_odom {
            Some(t) if now - t <= odom_timeout => {}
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

#[cfg(test)]
mod tests {
    use super::*;
    use stmr_config::fleet::Fleet;
    use stmr_ros2::{Quaternion, Vector3};

    fn fleet() -> Fleet {
        let text = "router = \"tcp/127.0.0.1:7447\"\nscenario = \"x\"\n[[robots]]\nid = 0\nnamespace = \"tb0\"\noffset = { x = 1.0, y = 2.0, theta = 1.5707963267948966 }\nlimits = { v_max = 0.2, omega_max = 1.0 }\n[[robots]]\nid = 1\nnamespace = \"tb1\"\ncmd_vel = \"twist-stamped\"\n";
        Fleet::from_toml_str(text, "f.toml").unwrap()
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
        assert_eq!(w.check(0.0, 0.5, 0.5), Err(Hold::OdometryStale));
        w.last_odom = Some(0.0);
        assert_eq!(w.check(0.1, 0.5, 0.5), Err(Hold::NoAgent));
        w.agent_alive = true;
        assert_eq!(w.check(0.1, 0.5, 0.5), Err(Hold::NoAgent));
        w.last_cmd = Some(0.1);
        assert_eq!(w.check(0.4, 0.5, 0.5), Ok(()));
        assert_eq!(w.check(0.7, 0.5, 0.5), Err(Hold::OdometryStale));
        w.last_odom = Some(0.7);
        assert_eq!(w.check(0.7, 0.5, 0.5), Err(Hold::AgentSilent));
        w.agent_alive = false;
        assert_eq!(w.check(0.7, 0.5, 0.5), Err(Hold::NoAgent));
    }
}
