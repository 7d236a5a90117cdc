//! `stmr deploy render`: every file a site needs, from its fleet file. Pure: [`render`] returns
//! the files (relative path, contents, whether private); the binary writes them.
//!
//! ```text
//! OUT/base/         fleet.toml, zenoh-router.json5, zenoh-client.json5, stmr-router.service,
//!                   stmr-relay.service
//! OUT/robot-<id>/   agent.env, stmr-agent.service, zenoh-client.json5, and either
//!                   zenoh-bridge-ros2dds.json5 + zenoh-bridge-ros2dds.service (mapping ros2dds)
//!                   or rmw-zenoh.env + zenoh-router-rmw.json5 (mapping rmw-zenoh)
//! OUT/INSTALL.md    where each file goes
//! ```
//!
//! With TLS ([`Tls`], the default; `--insecure` renders without) every link is `tls/…` with mutual authentication, the router
//! enforces [`crate::tls::access_control`], and the credentials are added:
//!
//! ```text
//! OUT/ca/           ca.pem, ca-key.pem: the site CA (keep it off the robots)
//! OUT/base/         zenoh-monitor.json5; tls/ca.pem, router*.pem, relay*.pem, monitor*.pem
//! OUT/robot-<id>/   tls/ca.pem, robot-<id>.pem, robot-<id>-key.pem, bridge-<id>.pem, bridge-<id>-key.pem
//! ```

use std::fmt::Write as _;
use std::path::PathBuf;

use serde_json::{Value, json};
use stmr_config::fleet::{CmdVelType, Fleet, KeyMapping, Robot};

use crate::tls::{Credential, MONITOR_CN, RELAY_CN, RouterEndpoint, SiteCa, TlsError, bridge_cn, robot_cn};

/// Where the rendered files are installed on each machine.
pub const ETC: &str = "/etc/stmr";
/// Where the binaries are installed.
pub const BIN: &str = "/usr/local/bin";

/// A Zenoh JSON5 configuration file: `//` comment lines, then `value` as (pretty) JSON, which
/// is JSON5 too. Built as a value, never as text, so nothing can be mis-quoted.
fn json5_file(comments: &[String], value: &Value) -> String {
    let mut out: String = comments.iter().map(|c| format!("// {c}\n")).collect();
    // A `Value` always serialises.
    out.push_str(&serde_json::to_string_pretty(value).unwrap_or_default());
    out.push('\n');
    out
}

/// The credentials of a secured deployment (`stmr deploy render`).
#[derive(Debug)]
pub struct Tls {
    pub ca: SiteCa,
    pub router: Credential,
    /// Every client identity: `relay`, `monitor`, then `robot-<k>` and `bridge-<k>` of each robot.
    pub clients: Vec<Credential>,
    /// The router endpoint every client connects to: the fleet's, as `tls/host:port`.
    pub endpoint: String,
    /// The router's access control for the fleet ([`crate::tls::access_control`]).
    pub access_control: Value,
}

impl Tls {
    /// Certificates for every identity of `fleet`, signed by `ca`, valid for `days`. The router's
    /// certificate names the fleet's router host and every name in `extra_sans` (e.g. `localhost`,
    /// `127.0.0.1`, another address of the base station).
    pub fn issue(fleet: &Fleet, ca: SiteCa, extra_sans: &[String], days: u32) -> Result<Self, TlsError> {
        let router = RouterEndpoint::parse(&fleet.router)?;
        let endpoint = router.with_protocol("tls")?;
        let access_control = crate::tls::access_control(fleet)?;
        let mut sans = vec![router.host];
        for s in extra_sans {
            if !sans.contains(s) {
                sans.push(s.clone());
            }
        }
        let router = ca.server(&sans, days)?;
        let mut clients = vec![ca.client(RELAY_CN, days)?, ca.client(MONITOR_CN, days)?];
        for r in &fleet.robots {
            clients.push(ca.client(&robot_cn(r.id), days)?);
            clients.push(ca.client(&bridge_cn(r.id), days)?);
        }
        Ok(Self { ca, router, clients, endpoint, access_control })
    }

    fn client(&self, cn: &str) -> Option<&Credential> {
        self.clients.iter().find(|c| c.cn == cn)
    }
}

/// One rendered file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rendered {
    /// Relative to the output directory.
    pub path: PathBuf,
    pub contents: String,
    /// A private key: written with mode 0600.
    pub private: bool,
}

fn file(path: PathBuf, contents: String) -> Rendered {
    Rendered { path, contents, private: false }
}

/// Where a certificate or key is installed.
fn tls_path(name: &str) -> String {
    format!("{ETC}/tls/{name}")
}

/// The `transport` section of a client identified by `cn`.
fn client_tls(cn: &str) -> Value {
    json!({ "link": { "tls": {
        "root_ca_certificate": tls_path("ca.pem"),
        "enable_mtls": true,
        "connect_certificate": tls_path(&format!("{cn}.pem")),
        "connect_private_key": tls_path(&format!("{cn}-key.pem")),
        "verify_name_on_connect": true,
    } } })
}

/// The router endpoint clients connect to, and the transport section of identity `cn` (TLS only).
fn link(fleet: &Fleet, tls: Option<&Tls>, cn: &str) -> (String, Option<Value>) {
    match tls {
        Some(t) => (t.endpoint.clone(), Some(client_tls(cn))),
        None => (fleet.router.clone(), None),
    }
}

/// `config` with the transport section, when there is one.
fn with_transport(mut config: Value, transport: Option<Value>) -> Value {
    if let (Some(t), Some(map)) = (transport, config.as_object_mut()) {
        map.insert("transport".to_owned(), t);
    }
    config
}

fn client_config(fleet: &Fleet, tls: Option<&Tls>, cn: &str) -> String {
    let (endpoint, transport) = link(fleet, tls, cn);
    let who = if tls.is_some() {
        format!("Its identity is certificate CN `{cn}`: the router's access control allows it only what `{cn}` needs.")
    } else {
        "An open deployment (rendered with `--insecure`): anyone who can reach the router can drive every robot. \
         Render without `--insecure` for TLS and access control (see deploy/README.md)."
            .to_owned()
    };
    let config = json!({
        "mode": "client",
        "connect": { "endpoints": [endpoint], "timeout_ms": 30000 },
        "scouting": { "multicast": { "enabled": false } },
    });
    json5_file(
        &["Zenoh client configuration of an STMR process: it talks to the site router only.".to_owned(), who],
        &with_transport(config, transport),
    )
}

/// A site router's per-link limit on `frame` and `cmd/*` (messages a second): a site runs in real
/// time, one frame or one agent's command a tick per link (20 Hz for the Turtlebots), so a
/// flooding client gets 50 ticks' worth through and no more.
pub const SITE_LINK_LIMIT_HZ: f64 = 1_000.0;

fn site_link_limits() -> Value {
    stmr_net::link_limits(SITE_LINK_LIMIT_HZ, SITE_LINK_LIMIT_HZ)
}

fn router_config(router: &RouterEndpoint, tls: Option<&Tls>) -> String {
    let (proto, port) = (router.protocol(), router.port);
    let scouting = json!({ "multicast": { "enabled": false }, "delay": 0 });
    let Some(tls) = tls else {
        return json5_file(
            &["The site's Zenoh router (one per site). Every robot and the base station connect to it.".to_owned()],
            &json!({
                "mode": "router",
                "listen": { "endpoints": [format!("{proto}/0.0.0.0:{port}")] },
                "scouting": scouting,
                "downsampling": site_link_limits(),
            }),
        );
    };
    let config = json!({
        "mode": "router",
        "listen": { "endpoints": [format!("tls/0.0.0.0:{port}")] },
        "scouting": scouting,
        "transport": { "link": { "tls": {
            "root_ca_certificate": tls_path("ca.pem"),
            "listen_certificate": tls_path("router.pem"),
            "listen_private_key": tls_path("router-key.pem"),
            "enable_mtls": true,
            "close_link_on_expiration": true,
        } } },
        "access_control": tls.access_control,
        "downsampling": site_link_limits(),
    });
    json5_file(
        &[
            "The site's Zenoh router (one per site), secured: TLS only, every client must present a".to_owned(),
            "certificate of the site CA (mutual TLS), and the access control below allows each identity".to_owned(),
            "(certificate common name) exactly what it needs; everything else is denied.".to_owned(),
        ],
        &config,
    )
}

fn router_unit(router: &RouterEndpoint, tls: Option<&Tls>) -> String {
    let (proto, port) = (router.protocol(), router.port);
    let (proto, exec) = match tls {
        Some(_) => ("tls", format!("{BIN}/stmr router --config {ETC}/zenoh-router.json5")),
        None => (proto, format!("{BIN}/stmr router --listen {proto}/0.0.0.0:{port} --link-limit {SITE_LINK_LIMIT_HZ}")),
    };
    format!(
        "[Unit]\nDescription=STMR site Zenoh router ({proto}/0.0.0.0:{port})\nAfter=network-online.target\n\
         Wants=network-online.target\n\n[Service]\n\
         # Or zenohd: ExecStart=/usr/bin/zenohd -c {ETC}/zenoh-router.json5\n\
         ExecStart={exec}\nRestart=always\nRestartSec=1\n\n\
         [Install]\nWantedBy=multi-user.target\n"
    )
}

fn relay_unit(fleet: &Fleet, tls: Option<&Tls>) -> String {
    // An open deployment says so on the relay's command line: the relay refuses plain TCP
    // otherwise.
    let connect = tls.map_or_else(|| " --insecure".to_owned(), |t| format!(" --connect {}", t.endpoint));
    format!(
        "[Unit]\nDescription=STMR relay: {n} robots of swarm {swarm} (one trial per start)\n\
         After=network-online.target stmr-router.service\nWants=network-online.target\n\n[Service]\n\
         Type=simple\n\
         # One trial: `systemctl start stmr-relay`; it stops every robot and exits when the scenario ends.\n\
         ExecStart=/bin/sh -c 'exec {BIN}/stmr-world relay --fleet {ETC}/fleet.toml --config {ETC}/zenoh-client.json5{connect} \
         --out /var/lib/stmr/runs/$(date +%%Y%%m%%d-%%H%%M%%S)'\n\
         StateDirectory=stmr\nKillSignal=SIGTERM\nTimeoutStopSec=10\nRestart=no\n\
         # `systemctl stop` ends a trial early (status 143, after zero velocity to every robot): no failure.\n\
         SuccessExitStatus=143\n",
        n = fleet.robots.len(),
        swarm = fleet.swarm
    )
}

fn agent_env(fleet: &Fleet, r: &Robot, tls: Option<&Tls>) -> String {
    format!(
        "# stmr-agent of robot {id} ({ns}); read by stmr-agent.service\nSTMR_ID={id}\nSTMR_CONNECT={router}\n\
         STMR_SWARM={swarm}\nRUST_LOG=info\n\
         # Zenoh on one thread (the agent would otherwise set it by re-executing itself)\nZENOH_RUNTIME=\"{runtime}\"\n",
        id = r.id,
        ns = r.ros_namespace(),
        router = link(fleet, tls, "").0,
        swarm = fleet.swarm,
        runtime = stmr_net::SINGLE_THREAD_RUNTIME
    )
}

fn agent_unit(r: &Robot) -> String {
    let after = match r.mapping {
        KeyMapping::Ros2dds => " zenoh-bridge-ros2dds.service",
        KeyMapping::RmwZenoh => "",
    };
    format!(
        "[Unit]\nDescription=STMR agent {id} (robot {ns})\nAfter=network-online.target{after}\n\
         Wants=network-online.target\n\n[Service]\nEnvironmentFile={ETC}/agent.env\n\
         # The agent fetches the run's scenario from the relay (waiting for it as long as needed) and\n\
         # exits when the relay's run ends; systemd restarts it for the next run.\n\
         ExecStart={BIN}/stmr-agent --id ${{STMR_ID}} --connect ${{STMR_CONNECT}} --swarm ${{STMR_SWARM}} \
         --config {ETC}/zenoh-client.json5 --scenario-timeout 86400 --exit-when-done\nRestart=always\nRestartSec=1\n\n\
         [Install]\nWantedBy=multi-user.target\n",
        id = r.id,
        ns = r.ros_namespace()
    )
}

fn bridge_config(fleet: &Fleet, r: &Robot, tls: Option<&Tls>) -> String {
    let (endpoint, transport) = link(fleet, tls, &bridge_cn(r.id));
    let (ns, odom, cmd) = (r.ros_namespace(), &r.odom_topic, &r.cmd_vel_topic);
    let config = json!({
        "plugins": { "ros2dds": {
            "nodename": "zenoh_bridge_ros2dds",
            "namespace": ns,
            "domain": r.domain_id,
            "allow": {
                "publishers": [format!(".*/{odom}")],
                "subscribers": [format!(".*/{cmd}")],
                "service_servers": [],
                "service_clients": [],
                "action_servers": [],
                "action_clients": [],
            },
            "pub_priorities": [format!(".*/{odom}=2:express")],
        } },
        "mode": "client",
        "connect": { "endpoints": [endpoint] },
        "scouting": { "multicast": { "enabled": false } },
    });
    json5_file(
        &[
            format!(
                "zenoh-bridge-ros2dds on robot {}: routes only its odometry out and its velocity commands in,",
                r.id
            ),
            format!("as {ns}/{odom} and {ns}/{cmd} on Zenoh (the robot's own ROS topics stay un-namespaced)."),
        ],
        &with_transport(config, transport),
    )
}

fn bridge_unit(r: &Robot) -> String {
    // zenoh-bridge-ros2dds routes only the topics of nodes announced on `ros_discovery_info`,
    // whose GIDs are 24 bytes before Iron and 16 since. Without ROS_DISTRO (a systemd unit has
    // no ROS environment) it assumes Iron and routes nothing from a Humble robot (found by
    // tests/tests/ros2dds_bridge.rs against the real bridge).
    format!(
        "[Unit]\nDescription=zenoh-bridge-ros2dds for robot {id} ({ns})\nAfter=network-online.target\n\
         Wants=network-online.target\n\n[Service]\nEnvironment=ROS_DOMAIN_ID={domain}\n\
         # The robot's ROS 2 distribution (the fleet's ros_distro; unset, from its cmd_vel, {cmd}): the bridge\n\
         # reads the robot's ros_discovery_info by it (before Iron its GIDs are 24 bytes), and routes nothing if it is wrong.\n\
         Environment=ROS_DISTRO={distro}\n\
         ExecStart=/usr/bin/zenoh-bridge-ros2dds -c {ETC}/zenoh-bridge-ros2dds.json5\nRestart=always\nRestartSec=1\n\n\
         [Install]\nWantedBy=multi-user.target\n",
        id = r.id,
        ns = r.ros_namespace(),
        domain = r.domain_id,
        cmd = match r.cmd_vel {
            CmdVelType::Twist => "twist",
            CmdVelType::TwistStamped => "twist-stamped",
        },
        distro = r.ros_distro
    )
}

fn rmw_env(r: &Robot) -> String {
    let ty = match r.cmd_vel {
        CmdVelType::Twist => "geometry_msgs/msg/Twist",
        CmdVelType::TwistStamped => "geometry_msgs/msg/TwistStamped",
    };
    format!(
        "# Source before launching the robot's ROS 2 nodes (rmw_zenoh, robot {id}).\n\
         # Launch them in namespace {ns}: the relay expects {odom} and {cmd} ({ty}).\n\
         export RMW_IMPLEMENTATION=rmw_zenoh_cpp\nexport ROS_DOMAIN_ID={domain}\n\
         # The robot's rmw_zenohd router bridges to the site router:\n\
         export ZENOH_ROUTER_CONFIG_URI={ETC}/zenoh-router-rmw.json5\n",
        id = r.id,
        ns = r.ros_namespace(),
        odom = r.odom_key(),
        cmd = r.cmd_vel_key(),
        domain = r.domain_id
    )
}

fn rmw_router(fleet: &Fleet, r: &Robot, tls: Option<&Tls>) -> String {
    let (endpoint, transport) = link(fleet, tls, &bridge_cn(r.id));
    let config = json!({
        "mode": "router",
        "listen": { "endpoints": ["tcp/localhost:7447"] },
        "connect": { "endpoints": [endpoint] },
        "scouting": { "multicast": { "enabled": false } },
    });
    json5_file(
        &["rmw_zenohd on the robot: local ROS 2 nodes use it, and it connects to the site router.".to_owned()],
        &with_transport(config, transport),
    )
}

fn install(fleet: &Fleet, tls: Option<&Tls>) -> String {
    let mut s = String::from("# Installing the rendered files\n\n");
    let router = tls.map_or(fleet.router.as_str(), |t| t.endpoint.as_str());
    let _ = writeln!(s, "Fleet of {} robots, swarm `{}`, site router `{router}`.\n", fleet.robots.len(), fleet.swarm);
    if tls.is_some() {
        let _ = writeln!(
            s,
            "Secured (TLS, mutual authentication, access control). `ca/` holds the site CA: keep `ca/ca-key.pem` \
             off every robot and the base station (it signs new certificates: `stmr deploy render` into this \
             directory again reuses it). On every machine `{ETC}/tls/` must be `chmod 700` and each `*-key.pem` \
             `chmod 600`, owned by the user the services run as (root by default).\n"
        );
    }
    let _ = writeln!(
        s,
        "Base station: copy `base/*` to `{ETC}/` (units to `/etc/systemd/system/`), install `stmr` and \
         `stmr-world` in `{BIN}`, then `systemctl enable --now stmr-router`. Each trial: `systemctl start stmr-relay`.\n"
    );
    for r in &fleet.robots {
        let host = r.host.as_deref().unwrap_or("(host not given)");
        let how = match r.mapping {
            KeyMapping::Ros2dds => "zenoh-bridge-ros2dds (`systemctl enable --now zenoh-bridge-ros2dds`)",
            KeyMapping::RmwZenoh => "rmw_zenoh (source `rmw-zenoh.env` before launching the robot)",
        };
        let _ = writeln!(
            s,
            "- robot {id} on `{host}`, namespace `{ns}`, via {how}: copy `robot-{id}/*` to `{ETC}/` and its \
             `*.service` units to `/etc/systemd/system/`, install `stmr-agent` in `{BIN}`, then \
             `systemctl daemon-reload` and `systemctl enable --now stmr-agent` (or unpack `stmr deploy bundle`'s \
             `robot-{id}.tar.gz` and run its `install.sh`, which does all of it). Odometry on `{odom}`, commands on `{cmd}`.",
            id = r.id,
            ns = r.ros_namespace(),
            odom = r.odom_key(),
            cmd = r.cmd_vel_key()
        );
    }
    s.push_str("\nSee deploy/README.md for the whole walk-through.\n");
    s
}

fn credential_files(dir: &std::path::Path, c: &Credential) -> [Rendered; 2] {
    [
        file(dir.join(format!("tls/{}.pem", c.cn)), c.cert_pem.clone()),
        Rendered { path: dir.join(format!("tls/{}-key.pem", c.cn)), contents: c.key_pem.clone(), private: true },
    ]
}

/// What a fleet may get wrong without being invalid, one sentence each, for the user to read
/// before deploying: robots bridged by zenoh-bridge-ros2dds on one DDS domain (their topics are
/// un-namespaced, so each bridge that hears another robot's DDS traffic routes that robot's
/// `/odom` as its own robot's: a test against the real bridge saw it).
#[must_use]
pub fn warnings(fleet: &Fleet) -> Vec<String> {
    let mut by_domain: std::collections::BTreeMap<u32, Vec<u32>> = std::collections::BTreeMap::new();
    for r in fleet.robots.iter().filter(|r| r.mapping == KeyMapping::Ros2dds) {
        by_domain.entry(r.domain_id).or_default().push(r.id);
    }
    by_domain
        .into_iter()
        .filter(|(_, ids)| ids.len() > 1)
        .map(|(domain, ids)| {
            let ids: Vec<String> = ids.iter().map(ToString::to_string).collect();
            format!(
                "robots {} share DDS domain {domain}: where their DDS traffic can reach each other (one Wi-Fi), each bridge also routes the other robots' /odom as its own robot's. Give each robot its own `domain_id` (and the same ROS_DOMAIN_ID on the robot), or keep each robot's DDS on the robot (ROS_LOCALHOST_ONLY=1 on Humble, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST on Jazzy, for its nodes and its bridge)",
                ids.join(", ")
            )
        })
        .collect()
}

/// Every file of the deployment of `fleet` (whose file text is `fleet_text`), secured when `tls`
/// is given; an error when the fleet's router is not an endpoint `proto/host:port`.
pub fn render(fleet: &Fleet, fleet_text: &str, tls: Option<&Tls>) -> Result<Vec<Rendered>, TlsError> {
    let router = RouterEndpoint::parse(&fleet.router)?;
    let base = PathBuf::from("base");
    let mut files = vec![
        file(base.join("fleet.toml"), fleet_text.to_owned()),
        file(base.join("zenoh-router.json5"), router_config(&router, tls)),
        file(base.join("zenoh-client.json5"), client_config(fleet, tls, RELAY_CN)),
        file(base.join("stmr-router.service"), router_unit(&router, tls)),
        file(base.join("stmr-relay.service"), relay_unit(fleet, tls)),
    ];
    if let Some(t) = tls {
        files.push(file(PathBuf::from("ca/ca.pem"), t.ca.cert_pem.clone()));
        files.push(Rendered { path: PathBuf::from("ca/ca-key.pem"), contents: t.ca.key_pem.clone(), private: true });
        files.push(file(base.join("zenoh-monitor.json5"), client_config(fleet, tls, MONITOR_CN)));
        files.push(file(base.join("tls/ca.pem"), t.ca.cert_pem.clone()));
        for c in [Some(&t.router), t.client(RELAY_CN), t.client(MONITOR_CN)].into_iter().flatten() {
            files.extend(credential_files(&base, c));
        }
    }
    for r in &fleet.robots {
        let dir = PathBuf::from(format!("robot-{}", r.id));
        files.push(file(dir.join("agent.env"), agent_env(fleet, r, tls)));
        files.push(file(dir.join("stmr-agent.service"), agent_unit(r)));
        files.push(file(dir.join("zenoh-client.json5"), client_config(fleet, tls, &robot_cn(r.id))));
        match r.mapping {
            KeyMapping::Ros2dds => {
                files.push(file(dir.join("zenoh-bridge-ros2dds.json5"), bridge_config(fleet, r, tls)));
                files.push(file(dir.join("zenoh-bridge-ros2dds.service"), bridge_unit(r)));
            }
            KeyMapping::RmwZenoh => {
                files.push(file(dir.join("rmw-zenoh.env"), rmw_env(r)));
                files.push(file(dir.join("zenoh-router-rmw.json5"), rmw_router(fleet, r, tls)));
            }
        }
        if let Some(t) = tls {
            files.push(file(dir.join("tls/ca.pem"), t.ca.cert_pem.clone()));
            for cn in [robot_cn(r.id), bridge_cn(r.id)] {
                if let Some(c) = t.client(&cn) {
                    files.extend(credential_files(&dir, c));
                }
            }
        }
    }
    files.push(file(PathBuf::from("INSTALL.md"), install(fleet, tls)));
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fleet() -> (Fleet, String) {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../fleets/turtlebot-5.toml")).unwrap();
        (Fleet::from_toml_str(&text, "turtlebot-5.toml").unwrap(), text)
    }

    #[test]
    fn robots_bridged_on_one_dds_domain_are_warned_about_and_the_paper_fleet_has_none() {
        let (f, text) = fleet();
        assert_eq!(warnings(&f), Vec::<String>::new());
        assert_eq!(f.robots.iter().map(|r| r.domain_id).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
        // The same fleet with every robot on the fleet-wide domain 0.
        let shared: String = text.lines().filter(|l| !l.starts_with("domain_id = ")).collect::<Vec<_>>().join("\n");
        let w = warnings(&Fleet::from_toml_str(&shared, "shared.toml").unwrap());
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].starts_with("robots 0, 1, 2, 3, 4 share DDS domain 0"), "{w:?}");
        // rmw_zenoh's keys carry the domain and the namespace: nothing to warn about.
        let rmw = shared.replace("mapping = \"ros2dds\"", "mapping = \"rmw-zenoh\"");
        assert!(rmw != shared);
        assert_eq!(warnings(&Fleet::from_toml_str(&rmw, "rmw.toml").unwrap()), Vec::<String>::new());
    }

    #[test]
    fn the_paper_fleet_renders_every_robot_and_the_base_station() {
        let (f, text) = fleet();
        let files = render(&f, &text, None).unwrap();
        let get =
            |p: &str| files.iter().find(|r| r.path.as_path() == std::path::Path::new(p)).map(|r| r.contents.as_str());
        assert!(files.iter().all(|r| !r.private && !r.path.starts_with("ca")));
        assert_eq!(get("base/fleet.toml"), Some(text.as_str()));
        assert!(get("base/zenoh-router.json5").unwrap().contains("\"tcp/0.0.0.0:7447\""));
        for id in 0..5 {
            let env = get(&format!("robot-{id}/agent.env")).unwrap();
            assert!(env.contains(&format!("STMR_ID={id}\n")) && env.contains("STMR_CONNECT=tcp/192.168.1.10:7447"));
            assert!(env.contains("STMR_SWARM=turtlebot"));
            let bridge = get(&format!("robot-{id}/zenoh-bridge-ros2dds.json5")).unwrap();
            let json: String = bridge.lines().filter(|l| !l.starts_with("//")).collect::<Vec<_>>().join("\n");
            let value: Value = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {bridge}"));
            assert_eq!(value["plugins"]["ros2dds"]["namespace"], format!("/tb{id}"), "{bridge}");
            assert!(bridge.contains("\"tcp/192.168.1.10:7447\""));
            // The bridge must know the robot's ROS 2 distribution (Humble: cmd_vel Twist) and
            // its own DDS domain.
            let unit = get(&format!("robot-{id}/zenoh-bridge-ros2dds.service")).unwrap();
            assert!(unit.contains(&format!("\nEnvironment=ROS_DOMAIN_ID={}\n", id + 1)), "{unit}");
            assert!(unit.contains("\nEnvironment=ROS_DISTRO=humble\n"), "{unit}");
            assert_eq!(value["plugins"]["ros2dds"]["domain"], id + 1, "{bridge}");
            assert!(
                get(&format!("robot-{id}/stmr-agent.service")).unwrap().contains("ExecStart=/usr/local/bin/stmr-agent")
            );
        }
        assert!(get("base/stmr-relay.service").unwrap().contains("stmr-world relay --fleet /etc/stmr/fleet.toml"));
        assert!(get("base/stmr-relay.service").unwrap().contains(" --insecure"), "an open render says so");
        // The relay's own status for a stop by SIGTERM is no failure of the unit.
        assert!(get("base/stmr-relay.service").unwrap().contains("\nSuccessExitStatus=143\n"));
    }

    #[test]
    fn the_paper_fleet_runs_the_papers_turtlebot_scenario() {
        let (f, _) = fleet();
        let s = stmr_config::cli::load(Some(&f.scenario), &f.set, None).unwrap();
        assert_eq!((s.agents as usize, s.speed, s.dwell.average_dwell_time()), (f.robots.len(), 0.11, 1.5));
        assert_eq!(f.robots.len(), 5);
        assert_eq!(f.watchdog_ms, 500);
    }

    #[test]
    fn rmw_zenoh_robots_get_rmw_files() {
        let (_, text) = fleet();
        let text = text.replacen("namespace = \"/tb0\"", "namespace = \"/tb0\"\nmapping = \"rmw-zenoh\"", 1);
        let f = Fleet::from_toml_str(&text, "f.toml").unwrap();
        let files = render(&f, &text, None).unwrap();
        assert!(files.iter().any(|r| r.path.as_path() == std::path::Path::new("robot-0/rmw-zenoh.env")
            && r.contents.contains("rmw_zenoh_cpp")));
        assert!(!files.iter().any(|r| r.path.as_path() == std::path::Path::new("robot-0/zenoh-bridge-ros2dds.json5")));
    }

    #[test]
    fn tls_renders_credentials_and_configs_zenoh_accepts() {
        let (_, text) = fleet();
        let text = text.replacen("namespace = \"/tb4\"", "namespace = \"/tb4\"\nmapping = \"rmw-zenoh\"", 1);
        let f = Fleet::from_toml_str(&text, "f.toml").unwrap();
        let ca = SiteCa::generate(10).unwrap();
        let tls = Tls::issue(&f, ca, &["localhost".into(), "192.168.1.10".into()], 10).unwrap();
        assert_eq!(tls.endpoint, "tls/192.168.1.10:7447");
        let files = render(&f, &text, Some(&tls)).unwrap();
        let get = |p: &str| {
            files.iter().find(|r| r.path.as_path() == std::path::Path::new(p)).unwrap_or_else(|| panic!("no {p}"))
        };
        // Private keys, and only they, are private; no robot gets the CA key or another's key.
        for r in &files {
            assert_eq!(r.private, r.contents.contains("PRIVATE KEY"), "{}", r.path.display());
            if r.path.starts_with("robot-3") && r.private {
                let name = r.path.file_name().unwrap().to_string_lossy().into_owned();
                assert!(["robot-3-key.pem", "bridge-3-key.pem"].contains(&name.as_str()), "{name}");
            }
        }
        assert!(
            get("ca/ca-key.pem").private
                && !files.iter().any(|r| r.path.ends_with("ca-key.pem") && !r.path.starts_with("ca"))
        );
        assert_eq!(get("robot-2/tls/ca.pem").contents, get("ca/ca.pem").contents);
        assert!(get("robot-2/agent.env").contents.contains("STMR_CONNECT=tls/192.168.1.10:7447\n"));
        assert!(get("base/stmr-relay.service").contents.contains("--connect tls/192.168.1.10:7447"));
        assert!(!get("base/stmr-relay.service").contents.contains("--insecure"));
        assert!(get("base/stmr-router.service").contents.contains("stmr router --config /etc/stmr/zenoh-router.json5"));
        let dir = tempfile::tempdir().unwrap();
        for (path, cn) in [
            ("base/zenoh-router.json5", None),
            ("base/zenoh-client.json5", Some("relay")),
            ("base/zenoh-monitor.json5", Some("monitor")),
            ("robot-2/zenoh-client.json5", Some("robot-2")),
            ("robot-2/zenoh-bridge-ros2dds.json5", Some("bridge-2")),
            ("robot-4/zenoh-router-rmw.json5", Some("bridge-4")),
        ] {
            let file = dir.path().join(path.replace('/', "-"));
            std::fs::write(&file, &get(path).contents).unwrap();
            let c = zenoh::Config::from_file(&file).unwrap_or_else(|e| panic!("{path}: {e}"));
            let tls_conf = c.get_json("transport/link/tls").unwrap();
            assert!(tls_conf.contains("\"enable_mtls\":true"), "{path}: {tls_conf}");
            let endpoints = c.get_json(if cn.is_some() { "connect/endpoints" } else { "listen/endpoints" }).unwrap();
            assert!(endpoints.contains("tls/"), "{path}: {endpoints}");
            if let Some(cn) = cn {
                assert!(tls_conf.contains(&format!("/etc/stmr/tls/{cn}.pem")), "{path}: {tls_conf}");
            } else {
                assert!(c.get_json("access_control/enabled").unwrap() == "true");
                assert!(c.get_json("access_control/default_permission").unwrap() == "\"deny\"");
                let limits = c.get_json("downsampling").unwrap();
                assert!(limits.contains("stmr/*/cmd/*") && limits.contains("1000"), "{limits}");
            }
        }
    }
}
