//! Real-robot path end to end on one machine: `stmr-world fake-robots` (five simulated Turtlebots
//! behind a pretend zenoh-bridge-ros2dds and rmw_zenoh) ↔ `stmr-world relay` ↔ five `stmr-agent`
//! processes, through a `stmr router` on its own loopback port (multicast scouting off). The
//! fake robots record what they really did; the tests hold the relay's run directory against it.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use stmr_config::fleet::Fleet;
use stmr_tests::{Reaped, bin, csv_rows, free_port, serial, summary, wait_until};

/// The shipped 5-Turtlebot fleet on a loopback router; robots 3 and 4 speak rmw_zenoh with
/// `TwistStamped` (Jazzy), the others zenoh-bridge-ros2dds with `Twist` (Humble).
fn fleet_file(dir: &Path, port: u16, seconds: f64) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/fleets/turtlebot-5.toml"))
        .unwrap()
        .replace("tcp/192.168.1.10:7447", &format!("tcp/127.0.0.1:{port}"))
        .replace(
            "scenario = \"turtlebot-5\"",
            &format!("scenario = \"turtlebot-5\"\nset = [\"duration={seconds:?}\"]"),
        );
    let mut text = text;
    for ns in ["/tb3", "/tb4"] {
        text = text.replace(
            &format!("namespace = \"{ns}\""),
            &format!("namespace = \"{ns}\"\nmapping = \"rmw-zenoh\"\ncmd_vel = \"twist-stamped\""),
        );
    }
    let path = dir.join("fleet.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs_f64()
}

/// Router, fake robots, relay and agents of one test.
struct Site {
    _router: Reaped,
    fake: Reaped,
    relay: Reaped,
    agents: Vec<Reaped>,
    dir: PathBuf,
    fleet: PathBuf,
    endpoint: String,
}

fn site(tmp: &Path, seconds: f64, fake_args: &[&str]) -> Site {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let dir = tmp.to_path_buf();
    let router = Reaped::spawn("stmr", &["router", "--listen", &endpoint], Some(&dir.join("router.log")));
    let fleet = fleet_file(&dir, port, seconds);
    let f = fleet.to_str().unwrap();
    let fake_out = dir.join("fake");
    let mut a = vec!["fake-robots", "--fleet", f, "--out", fake_out.to_str().unwrap()];
    a.extend_from_slice(fake_args);
    let fake = Reaped::spawn("stmr-world", &a, Some(&dir.join("fake.log")));
    let run = dir.join("run");
    let relay = Reaped::spawn(
        "stmr-world",
        &["relay", "--fleet", f, "--out", run.to_str().unwrap(), "--start-timeout", "60", "--insecure"],
        Some(&dir.join("relay.log")),
    );
    let agents = (0..5)
        .map(|i| {
            let id = i.to_string();
            // The router and the swarm come from the fleet file, as on a robot.
            Reaped::spawn(
                "stmr-agent",
                &["--id", &id, "--fleet", f, "--exit-when-done"],
                Some(&dir.join(format!("agent-{i}.log"))),
            )
        })
        .collect();
    Site { _router: router, fake, relay, agents, dir, fleet, endpoint }
}

impl Site {
    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }
    fn commands(&self) -> Vec<Vec<f64>> {
        csv_rows(&self.dir.join("fake/commands.csv"))
    }
    /// Commands robot `id` received at or after unix time `t`.
    fn commands_of(&self, id: u32, t: f64) -> Vec<(f64, f64, f64)> {
        self.commands().iter().filter(|r| r[1] == f64::from(id) && r[0] >= t).map(|r| (r[0], r[2], r[3])).collect()
    }
    /// Whether the last command robot `id` received is zero velocity, waiting up to 2 s (the fake
    /// robots flush their records every odometry tick).
    fn stopped(&self, id: u32) -> bool {
        wait_until(Duration::from_secs(2), || {
            self.commands_of(id, 0.0).last().is_some_and(|c| (c.1, c.2) == (0.0, 0.0))
        })
    }
    fn moving(&self, id: u32, t: f64) -> bool {
        self.commands_of(id, t).iter().any(|c| c.1 != 0.0)
    }
}

#[test]
fn agents_steer_fake_turtlebots_through_the_relay_and_the_record_matches_their_odometry() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (sigma, latency) = (0.002, "30");
    let mut s = site(tmp.path(), 6.0, &["--noise-xy", "0.002", "--noise-theta", "0.002", "--odom-latency-ms", latency]);
    let live = s.dir.join("live-metrics.csv");
    let mut monitor = Reaped::spawn(
        "stmr-monitor",
        &["--connect", &s.endpoint, "--swarm", "turtlebot", "--out", live.to_str().unwrap(), "--exit-when-done"],
        Some(&s.dir.join("monitor.log")),
    );
    let status = s.relay.wait_for(Duration::from_secs(120));
    assert!(status.is_some_and(|st| st.success()), "relay failed ({status:?}):\n{}", s.log("relay.log"));
    // The live monitor followed the relay run to its end.
    let status = monitor.wait_for(Duration::from_secs(30));
    assert!(status.is_some_and(|st| st.success()), "monitor: {status:?}\n{}", s.log("monitor.log"));
    assert!(csv_rows(&live).len() >= 100, "the monitor saw {} ticks", csv_rows(&live).len());
    // The agents end with the run (`--exit-when-done`, for a service manager to restart them).
    for (i, a) in s.agents.iter_mut().enumerate() {
        let status = a.wait_for(Duration::from_secs(10));
        assert!(status.is_some_and(|st| st.success()), "agent {i}: {status:?}");
    }
    let run = s.dir.join("run");
    let sum = summary(&run);
    assert_eq!(sum["runtime"]["mode"], "relay");
    assert_eq!(sum["ticks"], 120);
    assert_eq!(sum["runtime"]["dropped_total"], 0, "{}", sum["runtime"]);
    let events = sum["runtime"]["events"].as_array().unwrap();
    assert!(events.is_empty(), "nothing went wrong, yet: {events:?}");

    let fleet = Fleet::from_toml_str(&std::fs::read_to_string(&s.fleet).unwrap(), "fleet.toml").unwrap();
    let traj = csv_rows(&run.join("trajectories.csv"));
    let odom = csv_rows(&s.dir.join("fake/odom.csv"));
    let truth = csv_rows(&s.dir.join("fake/truth.csv"));
    assert_eq!(traj.len(), 121 * 5);
    for r in &fleet.robots {
        let id = f64::from(r.id);
        let o = r.offset;
        // The agents steered it: it received non-zero commands and moved.
        assert!(s.moving(r.id, 0.0), "robot {} never got a non-zero command", r.id);
        let mine: Vec<&Vec<f64>> = traj.iter().filter(|t| t[2] == id).collect();
        let (first, last) = (mine[0], mine[mine.len() - 1]);
        let travelled = (last[3] - first[3]).hypot(last[4] - first[4]);
        assert!(travelled > 0.3, "robot {} moved only {travelled} m", r.id);
        // Every recorded pose is one of the robot's own odometry samples, mapped by its offset
        // (computed here, independently of the relay).
        let mapped: Vec<(f64, f64, f64)> = odom
            .iter()
            .filter(|s| s[1] == id)
            .map(|s| {
                let (c, sn) = (o.theta.cos(), o.theta.sin());
                (o.x + c * s[2] - sn * s[3], o.y + sn * s[2] + c * s[3], o.theta + s[4])
            })
            .collect();
        for t in &mine {
            assert!(
                stmr_tests::pose_is_one_of(t[3], t[4], t[5], &mapped),
                "robot {} tick {}: ({}, {}, {}) is none of its odometry samples",
                r.id,
                t[0],
                t[3],
                t[4],
                t[5]
            );
            // …and lies on the robot's true path, within the odometry noise.
            let near = truth
                .iter()
                .filter(|u| u[1] == id)
                .map(|u| (u[2] - t[3]).hypot(u[3] - t[4]))
                .fold(f64::INFINITY, f64::min);
            assert!(near < 6.0 * sigma, "robot {} tick {}: {near} m from its true path", r.id, t[0]);
        }
    }
    // The report works on a relay run.
    let o = Command::new(bin("stmr-monitor")).arg("report").arg(&run).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(run.join("report/report.md").is_file());
    // After the run every robot was told to stop, and stopped.
    for r in &fleet.robots {
        assert!(s.stopped(r.id), "robot {} left moving", r.id);
    }
    s.fake.signal("TERM");
    let status = s.fake.wait_for(Duration::from_secs(10));
    assert!(status.is_some_and(|st| st.success()), "{}", s.log("fake.log"));
}

#[test]
fn a_killed_agent_stops_its_robot_within_the_watchdog_and_a_killed_relay_stops_every_robot() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let mut s = site(tmp.path(), 120.0, &[]);
    assert!(
        wait_until(Duration::from_secs(60), || (0..5).all(|i| s.moving(i, 0.0))),
        "robots never all moved:\n{}",
        s.log("relay.log")
    );
    std::thread::sleep(Duration::from_secs(1));
    // kill -9 agent 2: no stop command from it, only the relay can stop its robot.
    let killed = unix_now();
    s.agents[2].signal("KILL");
    std::thread::sleep(Duration::from_millis(2000));
    let watchdog = 0.5;
    let zero_at = s.commands_of(2, killed).iter().find(|c| (c.1, c.2) == (0.0, 0.0)).map(|c| c.0);
    let zero_at = zero_at.unwrap_or_else(|| panic!("robot 2 never got zero velocity:\n{}", s.log("relay.log")));
    eprintln!("robot 2 got zero velocity {:.3} s after its agent was killed", zero_at - killed);
    assert!(zero_at - killed <= watchdog + 0.25, "robot 2 stopped {} s after its agent died", zero_at - killed);
    assert!(!s.moving(2, zero_at + 1e-6), "robot 2 was moved again after being stopped");
    for i in [0, 1, 3, 4] {
        assert!(s.moving(i, killed + 1.0), "robot {i} stopped too");
    }
    // SIGSTOP agent 1: its liveliness token stays (the Zenoh lease is 10 s) but its commands stop,
    // so only the watchdog can stop its robot.
    let frozen = unix_now();
    s.agents[1].signal("STOP");
    std::thread::sleep(Duration::from_millis(1500));
    let zero_at = s.commands_of(1, frozen).iter().find(|c| (c.1, c.2) == (0.0, 0.0)).map(|c| c.0);
    let zero_at = zero_at.unwrap_or_else(|| panic!("robot 1 never got zero velocity:\n{}", s.log("relay.log")));
    eprintln!("robot 1 got zero velocity {:.3} s after its agent froze", zero_at - frozen);
    assert!(zero_at - frozen <= watchdog + 0.5, "robot 1 stopped {} s after its agent froze", zero_at - frozen);
    assert!(zero_at - frozen >= watchdog - 0.1, "robot 1 was stopped before the watchdog limit");
    assert!(!s.moving(1, zero_at + 1e-6), "robot 1 was moved while its agent was frozen");
    let thawed = unix_now();
    s.agents[1].signal("CONT");
    assert!(wait_until(Duration::from_secs(5), || s.moving(1, thawed)), "robot 1 never moved again");
    for i in [0, 3, 4] {
        assert!(s.moving(i, frozen + 1.0), "robot {i} stopped too");
    }
    // SIGTERM to the relay: every robot gets zero velocity, and keeps it.
    let term = unix_now();
    s.relay.signal("TERM");
    let status = s.relay.wait_for(Duration::from_secs(20)).expect("relay did not exit");
    // Not a success, nor a failure: 128 + SIGTERM, which the rendered unit's
    // `SuccessExitStatus=143` tells systemd is a normal stop.
    assert_eq!(status.code(), Some(143), "{status}:\n{}", s.log("relay.log"));
    assert!(s.log("relay.log").contains("stmr-world: interrupted at tick"), "{}", s.log("relay.log"));
    for i in 0..5 {
        assert!(s.stopped(i), "robot {i} left moving");
        let after = s.commands_of(i, term);
        assert!(after.iter().any(|c| (c.1, c.2) == (0.0, 0.0)), "robot {i} got no zero velocity after SIGTERM");
    }
    std::thread::sleep(Duration::from_millis(300));
    let sum = summary(&s.dir.join("run"));
    let events = sum["runtime"]["events"].as_array().unwrap();
    assert!(events.iter().any(|e| e["agent"] == 2 && e["kind"] == "lost"), "{events:?}");
    assert!(events.iter().any(|e| e["agent"] == 1 && e["kind"] == "watchdog"), "{events:?}");
    assert!(events.iter().any(|e| e["agent"] == 1 && e["kind"] == "resumed"), "{events:?}");
    let truth = csv_rows(&s.dir.join("fake/truth.csv"));
    for i in 0..5u32 {
        let last = truth.iter().rev().find(|r| r[1] == f64::from(i)).unwrap();
        assert_eq!((last[5], last[6]), (0.0, 0.0), "robot {i} still moving at the end");
    }
}

#[test]
fn a_relay_that_no_agent_joins_is_no_run() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let _router = Reaped::spawn("stmr", &["router", "--listen", &endpoint], None);
    let fleet = fleet_file(tmp.path(), port, 5.0);
    let f = fleet.to_str().unwrap();
    let _fake = Reaped::spawn("stmr-world", &["fake-robots", "--fleet", f], None);
    // The agents run under another swarm name: the relay sees every robot and no agent.
    let log = tmp.path().join("relay.log");
    let run = tmp.path().join("run");
    let args = ["relay", "--fleet", f, "--out", run.to_str().unwrap(), "--start-timeout", "3", "--insecure"];
    let mut relay = Reaped::spawn("stmr-world", &args, Some(&log));
    let status = relay.wait_for(Duration::from_secs(30)).expect("the relay did not give up");
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!status.success(), "{text}");
    assert!(text.contains("none of the 5 agents appeared within 3 s"), "{text}");
}

#[test]
fn an_agent_given_a_fleet_refuses_an_id_that_is_not_one_of_its_robots() {
    let tmp = tempfile::tempdir().unwrap();
    let fleet = fleet_file(tmp.path(), free_port(), 1.0);
    let o = Command::new(bin("stmr-agent")).args(["--id", "9", "--fleet"]).arg(&fleet).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("--id 9") && err.contains("fleet.toml") && err.contains("0, 1, 2, 3, 4"), "{err}");
    // --swarm would contradict the fleet's.
    let o =
        Command::new(bin("stmr-agent")).args(["--id", "1", "--swarm", "x", "--fleet"]).arg(&fleet).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("cannot be used with"));
}

#[test]
fn a_fleet_with_a_duplicate_id_or_namespace_is_refused_with_file_line_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let good = fleet_file(tmp.path(), 1, 1.0);
    let text = std::fs::read_to_string(&good).unwrap();
    for (from, to, field) in [
        ("id = 3\n", "id = 1\n", "robots[3].id"),
        ("namespace = \"/tb2\"", "namespace = \"tb1\"", "robots[2].namespace"),
    ] {
        let bad = tmp.path().join("bad.toml");
        let bad_text = text.replacen(from, to, 1);
        std::fs::write(&bad, &bad_text).unwrap();
        let line = text[..text.find(from).unwrap()].matches('\n').count() + 1;
        let out = tmp.path().join("deploy");
        for (exe, args) in [
            ("stmr-world", vec!["relay", "--fleet"]),
            ("stmr-world", vec!["fake-robots", "--fleet"]),
            ("stmr", vec!["deploy", "render", "--out", out.to_str().unwrap()]),
        ] {
            let o = Command::new(bin(exe)).args(&args).arg(&bad).output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success());
            let want = format!("{}:{line}: field `{field}`", bad.display());
            assert!(err.contains(&want), "{args:?}: expected {want:?} in:\n{err}");
        }
        assert!(!out.exists(), "nothing is rendered from a bad fleet");
    }
    // The good fleet renders.
    let out = tmp.path().join("deploy");
    let o = Command::new(bin("stmr")).args(["deploy", "render"]).arg(&good).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["base/stmr-relay.service", "robot-0/zenoh-bridge-ros2dds.json5", "robot-3/rmw-zenoh.env", "INSTALL.md"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Secured by default: a site CA, a certificate per process, TLS links, the relay without
    // --insecure.
    for f in ["ca/ca.pem", "base/tls/relay.pem", "robot-0/tls/robot-0.pem"] {
        assert!(out.join(f).is_file(), "{f} missing from a default render");
    }
    let relay_unit = std::fs::read_to_string(out.join("base/stmr-relay.service")).unwrap();
    assert!(relay_unit.contains("--connect tls/") && !relay_unit.contains("--insecure"), "{relay_unit}");
    // An open render says what it allows, and its relay says --insecure.
    let open = tmp.path().join("open");
    let o = Command::new(bin("stmr"))
        .args(["deploy", "render", "--insecure"])
        .arg(&good)
        .arg("--out")
        .arg(&open)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("can drive every robot"), "{err}");
    assert!(!open.join("ca/ca.pem").exists());
    let relay_unit = std::fs::read_to_string(open.join("base/stmr-relay.service")).unwrap();
    assert!(relay_unit.contains(" --insecure"), "{relay_unit}");
}

#[test]
fn the_relay_refuses_a_plain_link_unless_told() {
    let tmp = tempfile::tempdir().unwrap();
    let fleet = fleet_file(tmp.path(), free_port(), 5.0);
    let o = Command::new(bin("stmr-world"))
        .args(["relay", "--fleet"])
        .arg(&fleet)
        .args(["--out"])
        .arg(tmp.path().join("run"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the relay started on a plain link: {err}");
    assert!(err.contains("is a plain link") && err.contains("--insecure"), "{err}");
    assert!(!tmp.path().join("run").exists(), "nothing ran");
}

#[test]
fn bad_odometry_and_unknown_namespaces_are_counted_drops_and_no_robot_is_left_moving() {
    let _serial = serial();
    // zenoh needs a multi-thread runtime.
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(bad_input());
}

async fn bad_input() {
    use stmr_ros2::{Odometry, Quaternion};
    let tmp = tempfile::tempdir().unwrap();
    let mut s = site(tmp.path(), 5.0, &[]);
    let session =
        zenoh::open(stmr_net::ZenohArgs::client(&s.endpoint, "turtlebot").config(stmr_net::Mode::Client).unwrap())
            .await
            .unwrap();
    let good = stmr_ros2::encode_cdr(&Odometry::default()).unwrap();
    // NaN in the position, written past the encoder's validation.
    let mut nan = good.clone();
    let x_at = good.len() - 2 * 36 * 8 - 6 * 8 - 7 * 8;
    nan[x_at..x_at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    // A frame_id claiming 4 GiB.
    let mut hostile = good.clone();
    hostile[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    let mut header = good.clone();
    header[1] = 9;
    let mut far = Odometry::default();
    far.pose.pose.position.x = 100.0;
    far.pose.pose.orientation = Quaternion::from_yaw(1.0);
    let unknown = stmr_ros2::encode_cdr(&far).unwrap();
    let rmw_unknown = "0/tb7/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_00";
    let garbage: Vec<(&str, Vec<u8>)> = vec![
        ("tb0/odom", nan),
        ("tb1/odom", good[..good.len() - 5].to_vec()),
        ("tb2/odom", hostile),
        ("tb2/odom", header),
        ("tb2/odom", Vec::new()),
        ("tb9/odom", unknown.clone()),
        (rmw_unknown, unknown),
    ];
    assert!(wait_until(Duration::from_secs(60), || (0..5).all(|i| s.moving(i, 0.0))), "{}", s.log("relay.log"));
    for _ in 0..10 {
        for (key, bytes) in &garbage {
            session.put(*key, bytes.clone()).await.unwrap();
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let status = s.relay.wait_for(Duration::from_secs(60));
    assert!(status.is_some_and(|st| st.success()), "relay failed ({status:?}):\n{}", s.log("relay.log"));
    let sum = summary(&s.dir.join("run"));
    // The relay's own counters (the agents' and the monitor's are beside them, by process).
    let drops = &sum["runtime"]["drops"]["world"];
    for reason in ["odom/invalid", "odom/truncated", "odom/header", "odom/no-header", "odom/unknown-namespace"] {
        assert!(drops[reason].as_u64().unwrap_or(0) >= 10, "{reason}: {drops}");
    }
    assert_eq!(sum["ticks"], 100);
    // Nobody was disturbed: no robot lost its odometry, the agents are still running, and every
    // recorded pose is near its robot's start circle (the far-away unknown robot never got in).
    assert!(sum["runtime"]["events"].as_array().unwrap().is_empty(), "{}", sum["runtime"]["events"]);
    // No agent died of it: each ran to the end of the run and left cleanly.
    for (i, a) in s.agents.iter_mut().enumerate() {
        let status = a.wait_for(Duration::from_secs(10));
        assert!(status.is_some_and(|st| st.success()), "agent {i}: {status:?}");
    }
    let traj = csv_rows(&s.dir.join("run/trajectories.csv"));
    assert!(traj.iter().all(|t| t[3].hypot(t[4]) < 3.0), "a garbage pose reached the record");
    assert_eq!(traj.len(), 101 * 5);
    for i in 0..5 {
        assert!(s.stopped(i), "robot {i} left moving");
    }
    session.close().await.unwrap();
}
