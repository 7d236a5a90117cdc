//! `stmr deploy render`: every file a site needs, from its fleet file. Pure: [`render`] returns
//! (relative path, contents) pairs; the binary writes them.
//!
//! ```text
//! OUT/base/         fleet.toml, zenoh-router.json5, stmr-router.service, stmr-relay.service
//! OUT/robot-<id>/   agent.env, stmr-agent.service, zenoh-client.json5, and either
//!                   zenoh-bridge-ros2dds.json5 + zenoh-bridge-ros2dds.service (mapping ros2dds)
//!                   or rmw-zenoh.env + zenoh-router-rmw.json5 (mapping rmw-zenoh)
//! OUT/INSTALL.md    where each file goes
//! ```

use std::fmt::Write as _;
use std::path::PathBuf;

use stmr_proto::fleet::{CmdVelType, Fleet, KeyMapping, Robot};

/// Where the rendered files are installed on each machine.
pub const ETC: &str = "/etc/stmr";
/// Where the binaries are installed.
pub const BIN: &str = "/usr/local/bin";

/// The `proto/host:port` parts of an endpoint such as `tcp/10.0.0.1:7447` (port 7447 when absent).
fn split_endpoint(endpoint: &str) -> (&str, &str) {
    let (proto, rest) = endpoint.split_once('/').unwrap_or(("tcp", endpoint));
    let port = rest.rsplit_once(':').map_or("7447", |(_, p)| p);
    (proto, port)
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(", "))
}

fn client_config(fleet: &Fleet) -> String {
    format!(
        "// Zenoh client configuration of an STMR process: it talks to the site router only.\n\
         // For TLS, change the endpoint to tls/… and add transport.link.tls (see deploy/README.md).\n\
         {{\n  mode: \"client\",\n  connect: {{\n    endpoints: {},\n    timeout_ms: 30000,\n  }},\n  \
         scouting: {{ multicast: {{ enabled: false }} }},\n}}\n",
        json_list(std::slice::from_ref(&fleet.router))
    )
}

fn router_config(fleet: &Fleet) -> String {
    let (proto, port) = split_endpoint(&fleet.router);
    format!(
        "// The site's Zenoh router (one per site). Every robot and the base station connect to it.\n\
         {{\n  mode: \"router\",\n  listen: {{ endpoints: [\"{proto}/0.0.0.0:{port}\"] }},\n  \
         scouting: {{ multicast: {{ enabled: false }}, delay: 0 }},\n}}\n"
    )
}

fn router_unit(fleet: &Fleet) -> String {
    let (proto, port) = split_endpoint(&fleet.router);
    format!(
        "[Unit]\nDescription=STMR site Zenoh router ({proto}/0.0.0.0:{port})\nAfter=network-online.target\n\
         Wants=network-online.target\n\n[Service]\n\
         # Or zenohd: ExecStart=/usr/bin/zenohd -c {ETC}/zenoh-router.json5\n\
         ExecStart={BIN}/stmr router --listen {proto}/0.0.0.0:{port}\nRestart=always\nRestartSec=1\n\n\
         [Install]\nWantedBy=multi-user.target\n"
    )
}

fn relay_unit(fleet: &Fleet) -> String {
    format!(
        "[Unit]\nDescription=STMR relay: {n} robots of swarm {swarm} (one trial per start)\n\
         After=network-online.target stmr-router.service\nWants=network-online.target\n\n[Service]\n\
         Type=simple\n\
         # One trial: `systemctl start stmr-relay`; it stops every robot and exits when the scenario ends.\n\
         ExecStart=/bin/sh -c 'exec {BIN}/stmr-world relay --fleet {ETC}/fleet.toml --config {ETC}/zenoh-client.json5 \
         --out /var/lib/stmr/runs/$(date +%%Y%%m%%d-%%H%%M%%S)'\n\
         StateDirectory=stmr\nKillSignal=SIGTERM\nTimeoutStopSec=10\nRestart=no\n",
        n = fleet.robots.len(),
        swarm = fleet.swarm
    )
}

fn agent_env(fleet: &Fleet, r: &Robot) -> String {
    format!(
        "# stmr-agent of robot {id} ({ns}); read by stmr-agent.service\nSTMR_ID={id}\nSTMR_CONNECT={router}\n\
         STMR_SWARM={swarm}\nRUST_LOG=info\n",
        id = r.id,
        ns = r.ros_namespace(),
        router = fleet.router,
        swarm = fleet.swarm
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

fn bridge_config(fleet: &Fleet, r: &Robot) -> String {
    format!(
        "// zenoh-bridge-ros2dds on robot {id}: routes only its odometry out and its velocity commands in,\n\
         // as {ns}/{odom} and {ns}/{cmd} on Zenoh (the robot's own ROS topics stay un-namespaced).\n\
         {{\n  plugins: {{\n    ros2dds: {{\n      nodename: \"zenoh_bridge_ros2dds\",\n      namespace: \"{ns}\",\n      \
         domain: {domain},\n      allow: {{\n        publishers: [\".*/{odom}\"],\n        subscribers: [\".*/{cmd}\"],\n        \
         service_servers: [],\n        service_clients: [],\n        action_servers: [],\n        action_clients: [],\n      }},\n      \
         pub_priorities: [\".*/{odom}=2:express\"],\n    }},\n  }},\n  mode: \"client\",\n  \
         connect: {{ endpoints: {router} }},\n  scouting: {{ multicast: {{ enabled: false }} }},\n}}\n",
        id = r.id,
        ns = r.ros_namespace(),
        domain = r.domain_id,
        odom = r.odom_topic,
        cmd = r.cmd_vel_topic,
        router = json_list(std::slice::from_ref(&fleet.router))
    )
}

fn bridge_unit(r: &Robot) -> String {
    format!(
        "[Unit]\nDescription=zenoh-bridge-ros2dds for robot {id} ({ns})\nAfter=network-online.target\n\
         Wants=network-online.target\n\n[Service]\nEnvironment=ROS_DOMAIN_ID={domain}\n\
         ExecStart=/usr/bin/zenoh-bridge-ros2dds -c {ETC}/zenoh-bridge-ros2dds.json5\nRestart=always\nRestartSec=1\n\n\
         [Install]\nWantedBy=multi-user.target\n",
        id = r.id,
        ns = r.ros_namespace(),
        domain = r.domain_id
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

fn rmw_router(fleet: &Fleet) -> String {
    format!(
        "// rmw_zenohd on the robot: local ROS 2 nodes use it, and it connects to the site router.\n\
         {{\n  mode: \"router\",\n  listen: {{ endpoints: [\"tcp/localhost:7447\"] }},\n  \
         connect: {{ endpoints: {} }},\n  scouting: {{ multicast: {{ enabled: false }} }},\n}}\n",
        json_list(std::slice::from_ref(&fleet.router))
    )
}

fn install(fleet: &Fleet) -> String {
    let mut s = String::from("# Installing the rendered files\n\n");
    let _ = writeln!(
        s,
        "Fleet of {} robots, swarm `{}`, site router `{}`.\n",
        fleet.robots.len(),
        fleet.swarm,
        fleet.router
    );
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
            "- robot {id} on `{host}`, namespace `{ns}`, via {how}: copy `robot-{id}/*` to `{ETC}/`, install \
             `stmr-agent` in `{BIN}`, `systemctl enable --now stmr-agent`. Odometry on `{odom}`, commands on `{cmd}`.",
            id = r.id,
            ns = r.ros_namespace(),
            odom = r.odom_key(),
            cmd = r.cmd_vel_key()
        );
    }
    s.push_str("\nSee deploy/README.md for the whole walk-through.\n");
    s
}

/// Every file of the deployment of `fleet` (whose file text is `fleet_text`).
#[must_use]
pub fn render(fleet: &Fleet, fleet_text: &str) -> Vec<(PathBuf, String)> {
    let base = PathBuf::from("base");
    let mut files = vec![
        (base.join("fleet.toml"), fleet_text.to_owned()),
        (base.join("zenoh-router.json5"), router_config(fleet)),
        (base.join("zenoh-client.json5"), client_config(fleet)),
        (base.join("stmr-router.service"), router_unit(fleet)),
        (base.join("stmr-relay.service"), relay_unit(fleet)),
    ];
    for r in &fleet.robots {
        let dir = PathBuf::from(format!("robot-{}", r.id));
        files.push((dir.join("agent.env"), agent_env(fleet, r)));
        files.push((dir.join("stmr-agent.service"), agent_unit(r)));
        files.push((dir.join("zenoh-client.json5"), client_config(fleet)));
        match r.mapping {
            KeyMapping::Ros2dds => {
                files.push((dir.join("zenoh-bridge-ros2dds.json5"), bridge_config(fleet, r)));
                files.push((dir.join("zenoh-bridge-ros2dds.service"), bridge_unit(r)));
            }
            KeyMapping::RmwZenoh => {
                files.push((dir.join("rmw-zenoh.env"), rmw_env(r)));
                files.push((dir.join("zenoh-router-rmw.json5"), rmw_router(fleet)));
            }
        }
    }
    files.push((PathBuf::from("INSTALL.md"), install(fleet)));
    files
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fleet() -> (Fleet, String) {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/fleets/turtlebot-5.toml")).unwrap();
        (Fleet::from_toml_str(&text, "turtlebot-5.toml").unwrap(), text)
    }

    #[test]
    fn the_paper_fleet_renders_every_robot_and_the_base_station() {
        let (f, text) = fleet();
        let files = render(&f, &text);
        let get = |p: &str| files.iter().find(|(q, _)| q == &PathBuf::from(p)).map(|(_, c)| c.as_str());
        assert_eq!(get("base/fleet.toml"), Some(text.as_str()));
        assert!(get("base/zenoh-router.json5").unwrap().contains("\"tcp/0.0.0.0:7447\""));
        for id in 0..5 {
            let env = get(&format!("robot-{id}/agent.env")).unwrap();
            assert!(env.contains(&format!("STMR_ID={id}\n")) && env.contains("STMR_CONNECT=tcp/192.168.1.10:7447"));
            assert!(env.contains("STMR_SWARM=turtlebot"));
            let bridge = get(&format!("robot-{id}/zenoh-bridge-ros2dds.json5")).unwrap();
            assert!(bridge.contains(&format!("namespace: \"/tb{id}\"")), "{bridge}");
            assert!(bridge.contains("\"tcp/192.168.1.10:7447\""));
            assert!(
                get(&format!("robot-{id}/stmr-agent.service")).unwrap().contains("ExecStart=/usr/local/bin/stmr-agent")
            );
        }
        assert!(get("base/stmr-relay.service").unwrap().contains("stmr-world relay --fleet /etc/stmr/fleet.toml"));
    }

    #[test]
    fn the_paper_fleet_runs_the_papers_turtlebot_scenario() {
        let (f, _) = fleet();
        let s = crate::scenarios::load(Some(&f.scenario), &f.set, None).unwrap();
        assert_eq!((s.agents as usize, s.speed, s.dwell.average_dwell_time()), (f.robots.len(), 0.11, 1.5));
        assert_eq!(f.robots.len(), 5);
        assert_eq!(f.watchdog_ms, 500);
    }

    #[test]
    fn rmw_zenoh_robots_get_rmw_files() {
        let (_, text) = fleet();
        let text = text.replacen("namespace = \"/tb0\"", "namespace = \"/tb0\"\nmapping = \"rmw-zenoh\"", 1);
        let f = Fleet::from_toml_str(&text, "f.toml").unwrap();
        let files = render(&f, &text);
        assert!(files.iter().any(|(p, c)| p == &PathBuf::from("robot-0/rmw-zenoh.env") && c.contains("rmw_zenoh_cpp")));
        assert!(!files.iter().any(|(p, _)| p == &PathBuf::from("robot-0/zenoh-bridge-ros2dds.json5")));
    }
}
