//! Fleet files (TOML): the real robots of one site, what the relay needs to reach each of them
//! and what `stmr deploy render` writes for them. Errors name the file, the line and the field,
//! as scenario files do.
//!
//! ```toml
//! swarm = "default"
//! router = "tcp/192.168.1.10:7447"   # the site router every robot connects to
//! scenario = "turtlebot-5"           # built-in name, or a file relative to this one
//! watchdog_ms = 500                  # an agent silent this long gets its robot stopped
//! mapping = "ros2dds"                # default for every robot: "ros2dds" or "rmw-zenoh"
//! cmd_vel = "twist"                  # default: "twist" (Humble) or "twist-stamped" (Jazzy)
//! ros_distro = "humble"              # default: from cmd_vel (twist: humble, twist-stamped: jazzy)
//!
//! [[robots]]
//! id = 0
//! namespace = "/tb0"
//! offset = { x = 0.0, y = 0.0, theta = 0.0 }   # the robot's odometry frame in the arena
//! ```

use serde::{Deserialize, Serialize};

use crate::scenario::{Limits, ScenarioError, line_of_field, toml_error};
use stmr_proto::Invalid;
use stmr_proto::keys::Swarm;
use stmr_ros2::{ODOMETRY_DDS, ODOMETRY_HASH, TWIST_DDS, TWIST_HASH, TWIST_STAMPED_DDS, TWIST_STAMPED_HASH};

/// A fleet file error: file, line, field and message, like a scenario error.
pub type FleetError = ScenarioError;

/// How a robot's ROS 2 topics appear on Zenoh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KeyMapping {
    /// zenoh-bridge-ros2dds: `<ns>/<topic>`, payload = encapsulation header + CDR.
    Ros2dds,
    /// rmw_zenoh: `<domain>/<ns>/<topic>/<dds type>/<RIHS01 hash>`, with rmw_zenoh's attachment.
    RmwZenoh,
}

/// The message type a robot takes on `cmd_vel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CmdVelType {
    /// `geometry_msgs/msg/Twist` (Turtlebot3 on Humble).
    Twist,
    /// `geometry_msgs/msg/TwistStamped` (Turtlebot3 on Jazzy).
    TwistStamped,
}

/// A robot's odometry frame in the arena frame: arena = offset ∘ odometry.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Offset {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Offset {
    /// Map a pose of the odometry frame into the arena frame.
    #[must_use]
    pub fn to_arena(&self, x: f64, y: f64, theta: f64) -> (f64, f64, f64) {
        let (s, c) = self.theta.sin_cos();
        (self.x + c * x - s * y, self.y + s * x + c * y, stmr_proto::wrap_angle(self.theta + theta))
    }

    /// Map an arena pose into the odometry frame (the inverse of [`Offset::to_arena`]).
    #[must_use]
    pub fn to_odometry(&self, x: f64, y: f64, theta: f64) -> (f64, f64, f64) {
        let (s, c) = self.theta.sin_cos();
        let (dx, dy) = (x - self.x, y - self.y);
        (c * dx + s * dy, -s * dx + c * dy, stmr_proto::wrap_angle(theta - self.theta))
    }
}

/// One robot as written in the file; unset fields take the fleet's defaults.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    id: u32,
    namespace: String,
    #[serde(default)]
    host: Option<String>,
    #[serde(default)]
    mapping: Option<KeyMapping>,
    #[serde(default)]
    cmd_vel: Option<CmdVelType>,
    #[serde(default)]
    ros_distro: Option<String>,
    #[serde(default)]
    offset: Offset,
    #[serde(default)]
    limits: Option<Limits>,
    #[serde(default)]
    domain_id: Option<u32>,
    #[serde(default)]
    odom_topic: Option<String>,
    #[serde(default)]
    cmd_vel_topic: Option<String>,
    #[serde(default)]
    odom_hash: Option<String>,
    #[serde(default)]
    cmd_vel_hash: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FleetFile {
    #[serde(default = "default_swarm")]
    swarm: String,
    router: String,
    scenario: String,
    #[serde(default)]
    set: Vec<String>,
    #[serde(default = "default_ms")]
    watchdog_ms: u64,
    #[serde(default = "default_ms")]
    odom_timeout_ms: u64,
    #[serde(default)]
    domain_id: u32,
    #[serde(default = "default_mapping")]
    mapping: KeyMapping,
    #[serde(default = "default_cmd_vel")]
    cmd_vel: CmdVelType,
    #[serde(default)]
    ros_distro: Option<String>,
    #[serde(default)]
    limits: Limits,
    #[serde(default)]
    robots: Vec<RobotFile>,
}

fn default_swarm() -> String {
    stmr_proto::keys::DEFAULT_SWARM.to_owned()
}
fn default_ms() -> u64 {
    500
}
fn default_mapping() -> KeyMapping {
    KeyMapping::Ros2dds
}
fn default_cmd_vel() -> CmdVelType {
    CmdVelType::Twist
}

/// One robot, every default resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// The agent that steers it (0..N−1).
    pub id: u32,
    /// ROS namespace without leading or trailing `/` (empty: none).
    pub namespace: String,
    /// Host name or address of the robot, for the deployment files.
    pub host: Option<String>,
    pub mapping: KeyMapping,
    pub cmd_vel: CmdVelType,
    /// The robot's ROS 2 distribution (`humble`, `iron`, `jazzy`, …): the bridge reads the
    /// robot's discovery data by it.
    pub ros_distro: String,
    pub offset: Offset,
    pub limits: Limits,
    pub domain_id: u32,
    pub odom_topic: String,
    pub cmd_vel_topic: String,
    /// RIHS01 hashes used in rmw_zenoh keys.
    pub odom_hash: String,
    pub cmd_vel_hash: String,
}

impl Robot {
    fn topic(&self, topic: &str) -> String {
        if self.namespace.is_empty() { topic.to_owned() } else { format!("{}/{topic}", self.namespace) }
    }

    /// The ROS namespace as ROS writes it (`/tb0`, or `/` for none).
    #[must_use]
    pub fn ros_namespace(&self) -> String {
        format!("/{}", self.namespace)
    }

    /// Key expression the robot's odometry arrives on. For rmw_zenoh the hash position is `*`,
    /// so a robot on another ROS distribution (another hash) is still heard.
    #[must_use]
    pub fn odom_subscription(&self) -> String {
        match self.mapping {
            KeyMapping::Ros2dds => self.topic(&self.odom_topic),
            KeyMapping::RmwZenoh => format!("{}/{}/{ODOMETRY_DDS}/*", self.domain_id, self.topic(&self.odom_topic)),
        }
    }

    /// Key the robot's odometry is published on (by the robot, or by `fake-robots`).
    #[must_use]
    pub fn odom_key(&self) -> String {
        match self.mapping {
            KeyMapping::Ros2dds => self.topic(&self.odom_topic),
            KeyMapping::RmwZenoh => {
                format!("{}/{}/{ODOMETRY_DDS}/{}", self.domain_id, self.topic(&self.odom_topic), self.odom_hash)
            }
        }
    }

    /// Key the robot's velocity commands are published on.
    #[must_use]
    pub fn cmd_vel_key(&self) -> String {
        match self.mapping {
            KeyMapping::Ros2dds => self.topic(&self.cmd_vel_topic),
            KeyMapping::RmwZenoh => {
                let dds = match self.cmd_vel {
                    CmdVelType::Twist => TWIST_DDS,
                    CmdVelType::TwistStamped => TWIST_STAMPED_DDS,
                };
                format!("{}/{}/{dds}/{}", self.domain_id, self.topic(&self.cmd_vel_topic), self.cmd_vel_hash)
            }
        }
    }
}

/// A validated fleet.
#[derive(Debug, Clone, PartialEq)]
pub struct Fleet {
    pub swarm: String,
    pub router: String,
    /// Scenario: a built-in name or a path (relative paths are relative to the fleet file).
    pub scenario: String,
    /// `KEY=VALUE` overrides of the scenario.
    pub set: Vec<String>,
    pub watchdog_ms: u64,
    pub odom_timeout_ms: u64,
    /// Robots sorted by id; ids are exactly 0..N−1.
    pub robots: Vec<Robot>,
}

/// Most robots a fleet may list.
pub const MAX_ROBOTS: usize = 1000;

/// A ROS name (namespace or topic): `[A-Za-z0-9_]` segments separated by single `/`, which can
/// never hold Zenoh key-expression syntax.
fn ros_name_ok(s: &str, allow_empty: bool) -> bool {
    if s.is_empty() {
        return allow_empty;
    }
    s.len() <= 200
        && s.split('/').all(|seg| !seg.is_empty() && seg.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'))
}

/// The ROS 2 distributions the bridge knows (`zenoh-bridge-ros2dds` reads `ROS_DISTRO`).
pub const ROS_DISTROS: [&str; 5] = ["humble", "iron", "jazzy", "kilted", "rolling"];

fn distro_ok(d: &str) -> Result<(), String> {
    if ROS_DISTROS.contains(&d) {
        Ok(())
    } else {
        Err(format!("{d:?} is not a ROS 2 distribution this bridge knows: one of {}", ROS_DISTROS.join(", ")))
    }
}

fn hash_ok(s: &str) -> bool {
    !s.is_empty() && s.len() <= 100 && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
}

/// 1-based line of `field` in the `index`-th `[[table]]` entry (or of the entry's header).
fn line_in_entry(text: &str, table: &str, index: usize, field: &str) -> Option<usize> {
    crate::spans::Spans::of(text).line_of(&format!("{table}.{field}"), Some(index))
}

impl Fleet {
    /// Parse and validate a fleet file; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, FleetError> {
        let raw: FleetFile = toml::from_str(text).map_err(|e| toml_error(text, source, &e))?;
        let top = |field: &str, message: String| FleetError {
            file: source.to_owned(),
            line: line_of_field(text, field),
            field: Some(field.to_owned()),
            message,
        };
        let at = |index: usize, field: &str, message: String| FleetError {
            file: source.to_owned(),
            line: line_in_entry(text, "robots", index, field),
            field: Some(format!("robots[{index}].{field}")),
            message,
        };
        Swarm::new(&raw.swarm).map_err(|e| top("swarm", e.to_string()))?;
        if raw.router.trim().is_empty() || raw.router.contains(char::is_whitespace) {
            return Err(top("router", format!("{:?} is not a Zenoh endpoint such as tcp/10.0.0.1:7447", raw.router)));
        }
        if raw.scenario.trim().is_empty() {
            return Err(top("scenario", "must name a scenario file or a built-in scenario".into()));
        }
        for (field, ms) in [("watchdog_ms", raw.watchdog_ms), ("odom_timeout_ms", raw.odom_timeout_ms)] {
            if !(10..=60_000).contains(&ms) {
                return Err(top(field, format!("must be in 10..=60000 ms, got {ms}")));
            }
        }
        check_limits(&raw.limits).map_err(|e| top(e.field, e.reason))?;
        if let Some(d) = &raw.ros_distro {
            distro_ok(d).map_err(|m| top("ros_distro", m))?;
        }
        if raw.robots.is_empty() {
            return Err(top("robots", "the fleet has no [[robots]]".into()));
        }
        if raw.robots.len() > MAX_ROBOTS {
            return Err(top("robots", format!("at most {MAX_ROBOTS} robots, got {}", raw.robots.len())));
        }
        let n = raw.robots.len();
        let mut robots: Vec<Robot> = Vec::with_capacity(n);
        for (i, r) in raw.robots.iter().enumerate() {
            if r.id as usize >= n {
                return Err(at(i, "id", format!("ids must be 0..{} (one per robot), got {}", n - 1, r.id)));
            }
            if let Some(j) = robots.iter().position(|o| o.id == r.id) {
                return Err(at(i, "id", format!("duplicate id {}: robots[{j}] has it too", r.id)));
            }
            let namespace = r.namespace.trim_matches('/').to_owned();
            if !ros_name_ok(&namespace, true) {
                return Err(at(i, "namespace", format!("{:?} is not a ROS namespace ([A-Za-z0-9_/])", r.namespace)));
            }
            if let Some(j) = robots.iter().position(|o| o.namespace == namespace) {
                return Err(at(
                    i,
                    "namespace",
                    format!("duplicate namespace {:?}: robots[{j}] has it too", r.namespace),
                ));
            }
            let odom_topic = r.odom_topic.clone().unwrap_or_else(|| "odom".into());
            let cmd_vel_topic = r.cmd_vel_topic.clone().unwrap_or_else(|| "cmd_vel".into());
            for (field, t) in [("odom_topic", &odom_topic), ("cmd_vel_topic", &cmd_vel_topic)] {
                if !ros_name_ok(t.trim_matches('/'), false) {
                    return Err(at(i, field, format!("{t:?} is not a ROS topic name")));
                }
            }
            let o = r.offset;
            if ![o.x, o.y, o.theta].iter().all(|v| v.is_finite()) {
                return Err(at(i, "offset", "x, y and theta must be finite".into()));
            }
            let limits = r.limits.clone().unwrap_or_else(|| raw.limits.clone());
            check_limits(&limits).map_err(|e| at(i, e.field, e.reason))?;
            let cmd_vel = r.cmd_vel.unwrap_or(raw.cmd_vel);
            // Unset: the distribution whose Turtlebot3 takes that cmd_vel type.
            let ros_distro = r.ros_distro.clone().or_else(|| raw.ros_distro.clone()).unwrap_or_else(|| {
                match cmd_vel {
                    CmdVelType::Twist => "humble",
                    CmdVelType::TwistStamped => "jazzy",
                }
                .to_owned()
            });
            distro_ok(&ros_distro).map_err(|m| at(i, "ros_distro", m))?;
            let odom_hash = r.odom_hash.clone().unwrap_or_else(|| ODOMETRY_HASH.into());
            let cmd_vel_hash = r.cmd_vel_hash.clone().unwrap_or_else(|| match cmd_vel {
                CmdVelType::Twist => TWIST_HASH.into(),
                CmdVelType::TwistStamped => TWIST_STAMPED_HASH.into(),
            });
            for (field, h) in [("odom_hash", &odom_hash), ("cmd_vel_hash", &cmd_vel_hash)] {
                if !hash_ok(h) {
                    return Err(at(i, field, format!("{h:?} is not a type hash such as RIHS01_<hex>")));
                }
            }
            if let Some(h) = &r.host
                && (h.is_empty() || h.contains(char::is_whitespace))
            {
                return Err(at(i, "host", format!("{h:?} is not a host name")));
            }
            robots.push(Robot {
                id: r.id,
                namespace,
                host: r.host.clone(),
                mapping: r.mapping.unwrap_or(raw.mapping),
                cmd_vel,
                ros_distro,
                offset: o,
                limits,
                domain_id: r.domain_id.unwrap_or(raw.domain_id),
                odom_topic: odom_topic.trim_matches('/').to_owned(),
                cmd_vel_topic: cmd_vel_topic.trim_matches('/').to_owned(),
                odom_hash,
                cmd_vel_hash,
            });
        }
        robots.sort_by_key(|r| r.id);
        Ok(Self {
            swarm: raw.swarm,
            router: raw.router,
            scenario: raw.scenario,
            set: raw.set,
            watchdog_ms: raw.watchdog_ms,
            odom_timeout_ms: raw.odom_timeout_ms,
            robots,
        })
    }

    /// The robot steered by agent `id`.
    #[must_use]
    pub fn robot(&self, id: u32) -> Option<&Robot> {
        self.robots.get(id as usize).filter(|r| r.id == id)
    }

    /// Number of robots (= agents).
    #[must_use]
    pub fn len(&self) -> u32 {
        // At most MAX_ROBOTS.
        #[allow(clippy::cast_possible_truncation)]
        let n = self.robots.len() as u32;
        n
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }
}

fn check_limits(l: &Limits) -> Result<(), Invalid> {
    for (field, x) in [("limits.v_max", l.v_max), ("limits.omega_max", l.omega_max)] {
        if !(x.is_finite() && x > 0.0) {
            return Err(Invalid::new(field, format!("must be a finite number > 0, got {x}")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const FLEET: &str = r#"swarm = "lab"
router = "tcp/10.0.0.1:7447"
scenario = "turtlebot-5"
cmd_vel = "twist-stamped"

[[robots]]
id = 1
namespace = "/tb1/"
offset = { x = 1.0, y = 0.0, theta = 1.5707963267948966 }

[[robots]]
id = 0
namespace = "tb0"
mapping = "rmw-zenoh"
cmd_vel = "twist"
limits = { v_max = 0.1, omega_max = 1.0 }
"#;

    #[test]
    fn parses_resolves_and_maps_keys() {
        let f = Fleet::from_toml_str(FLEET, "f.toml").unwrap();
        assert_eq!(f.len(), 2);
        assert_eq!((f.swarm.as_str(), f.watchdog_ms), ("lab", 500));
        let (r0, r1) = (f.robot(0).unwrap(), f.robot(1).unwrap());
        assert_eq!(r1.odom_key(), "tb1/odom");
        assert_eq!(r1.cmd_vel_key(), "tb1/cmd_vel");
        assert_eq!(r1.cmd_vel, CmdVelType::TwistStamped);
        assert_eq!(r1.ros_namespace(), "/tb1");
        assert_eq!(r0.odom_subscription(), "0/tb0/odom/nav_msgs::msg::dds_::Odometry_/*");
        assert_eq!(r0.odom_key(), format!("0/tb0/odom/nav_msgs::msg::dds_::Odometry_/{ODOMETRY_HASH}"));
        assert_eq!(r0.cmd_vel_key(), format!("0/tb0/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}"));
        assert_eq!(r0.limits.v_max, 0.1);
        assert_eq!(r1.limits, Limits::default());
        // ROS 2 distribution: from cmd_vel unless given, per robot or for the fleet.
        assert_eq!((r0.ros_distro.as_str(), r1.ros_distro.as_str()), ("humble", "jazzy"));
        let iron = FLEET.replace("cmd_vel = \"twist\"\n", "cmd_vel = \"twist\"\nros_distro = \"iron\"\n");
        let f = Fleet::from_toml_str(&iron, "f.toml").unwrap();
        assert_eq!(
            (f.robot(0).unwrap().ros_distro.as_str(), f.robot(1).unwrap().ros_distro.as_str()),
            ("iron", "jazzy")
        );
        let fleetwide =
            FLEET.replace("cmd_vel = \"twist-stamped\"\n", "cmd_vel = \"twist-stamped\"\nros_distro = \"rolling\"\n");
        let f = Fleet::from_toml_str(&fleetwide, "f.toml").unwrap();
        assert!(f.robots.iter().all(|r| r.ros_distro == "rolling"));
        let e = Fleet::from_toml_str(&iron.replace("\"iron\"", "\"foxy\""), "f.toml").unwrap_err();
        assert_eq!((e.field.as_deref(), e.line), (Some("robots[1].ros_distro"), Some(16)), "{e}");
        assert!(e.to_string().contains("humble, iron, jazzy"), "{e}");
    }

    #[test]
    fn offsets_are_inverse_rigid_motions() {
        let o = Offset { x: 1.0, y: -2.0, theta: 2.5 };
        let (x, y, t) = o.to_arena(0.3, 0.4, 0.1);
        let (a, b, c) = o.to_odometry(x, y, t);
        assert!((a - 0.3).abs() < 1e-12 && (b - 0.4).abs() < 1e-12 && (c - 0.1).abs() < 1e-12);
        // Rotating by +90°: odometry +x is arena +y.
        let q = Offset { x: 1.0, y: 0.0, theta: std::f64::consts::FRAC_PI_2 };
        let (x, y, _) = q.to_arena(1.0, 0.0, 0.0);
        assert!((x - 1.0).abs() < 1e-12 && (y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn duplicates_are_named_with_line_and_field() {
        let dup_id = FLEET.replace("id = 0", "id = 1");
        let e = Fleet::from_toml_str(&dup_id, "f.toml").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (Some(12), Some("robots[1].id")), "{e}");
        assert!(e.to_string().starts_with("f.toml:12: field `robots[1].id`: duplicate id 1"), "{e}");
        let dup_ns = FLEET.replace("namespace = \"tb0\"", "namespace = \"/tb1\"");
        let e = Fleet::from_toml_str(&dup_ns, "f.toml").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (Some(13), Some("robots[1].namespace")), "{e}");
        let gap = FLEET.replace("id = 0", "id = 7");
        assert_eq!(Fleet::from_toml_str(&gap, "f.toml").unwrap_err().field.as_deref(), Some("robots[1].id"));
    }

    #[test]
    fn bad_values_are_named() {
        for (from, to, field, line) in [
            ("namespace = \"tb0\"", "namespace = \"tb*\"", "robots[1].namespace", 13),
            ("v_max = 0.1", "v_max = -0.1", "robots[1].limits.v_max", 16),
            ("swarm = \"lab\"", "swarm = \"a/b\"", "swarm", 1),
            ("theta = 1.5707963267948966", "theta = nan", "robots[0].offset", 9),
        ] {
            let e = Fleet::from_toml_str(&FLEET.replace(from, to), "f.toml").unwrap_err();
            assert_eq!((e.field.as_deref(), e.line), (Some(field), Some(line)), "{e}");
        }
        let e =
            Fleet::from_toml_str(&FLEET.replace("mapping = \"rmw-zenoh\"", "mapping = \"dds\""), "f.toml").unwrap_err();
        assert_eq!(e.line, Some(14), "{e}");
        let e = Fleet::from_toml_str(&FLEET.replace("router = ", "routr = "), "f.toml").unwrap_err();
        assert!(e.field.as_deref().is_some_and(|f| f.contains("rout")), "{e}");
    }
}
