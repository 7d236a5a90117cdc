//! Secured deployments (SPEC §9) end to end: `stmr deploy render --tls` for a two-robot fleet,
//! `stmr router --config` with the rendered router configuration (mutual TLS, access control) on
//! its own loopback port, and Zenoh clients opened from the rendered client configurations. The
//! router must deliver what each identity is allowed to send and nothing else, and refuse
//! clients without a certificate of the site CA.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use stmr_tests::{Reaped, bin, free_port, wait_until};

/// Longer than the site router's per-link interval on `cmd/*` (1 ms, `SITE_LINK_LIMIT_HZ`), so
/// that two puts of one test session both pass it.
const LINK_GAP: Duration = Duration::from_millis(20);

const SWARM: &str = "tlstest";

fn fleet_text(port: u16) -> String {
    format!(
        "swarm = \"{SWARM}\"\nrouter = \"tcp/127.0.0.1:{port}\"\nscenario = \"turtlebot-5\"\nset = [\"agents=2\"]\n\n\
         [[robots]]\nid = 0\nnamespace = \"/tb0\"\n\n[[robots]]\nid = 1\nnamespace = \"/tb1\"\n"
    )
}

/// `stmr deploy render FLEET --out OUT --tls --tls-san 127.0.0.1` of the two-robot fleet.
fn render(dir: &Path, port: u16) -> PathBuf {
    render_fleet(dir, &fleet_text(port))
}

/// The same for a fleet file of text `fleet` (written as `dir/fleet.toml`); returns OUT.
fn render_fleet(dir: &Path, fleet: &str) -> PathBuf {
    let file = dir.join("fleet.toml");
    std::fs::write(&file, fleet).unwrap();
    let out = dir.join("out");
    let o = Command::new(bin("stmr"))
        .args(["deploy", "render"])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .args(["--tls", "--tls-san", "127.0.0.1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "render failed: {}", String::from_utf8_lossy(&o.stderr));
    out
}

/// "Install" a rendered configuration of machine directory `machine` (e.g. `base`,
/// `robot-1`): its `/etc/stmr/tls/` paths point into that directory's `tls/` instead.
fn install(out: &Path, machine: &str, config: &str) -> PathBuf {
    let text = std::fs::read_to_string(out.join(machine).join(config)).unwrap();
    assert!(text.contains("/etc/stmr/tls/"), "{machine}/{config} names no credentials:\n{text}");
    let tls = out.join(machine).join("tls");
    let installed = out.join(format!("installed-{machine}-{config}"));
    std::fs::write(&installed, text.replace("/etc/stmr/tls/", &format!("{}/", tls.display()))).unwrap();
    installed
}

async fn open(config: &Path) -> zenoh::Result<zenoh::Session> {
    let mut c = zenoh::Config::from_file(config).unwrap();
    c.insert_json5("connect/timeout_ms", "5000").unwrap();
    zenoh::open(c).await
}

type Received = Arc<Mutex<Vec<(String, String)>>>;

async fn collect(session: &zenoh::Session, key: &str) -> (zenoh::pubsub::Subscriber<()>, Received) {
    let got: Received = Arc::default();
    let g = got.clone();
    let sub = session
        .declare_subscriber(key)
        .callback(move |s| {
            let payload = String::from_utf8_lossy(&s.payload().to_bytes()).into_owned();
            g.lock().unwrap().push((s.key_expr().as_str().to_owned(), payload));
        })
        .await
        .unwrap();
    (sub, got)
}

fn has(got: &Received, key: &str, payload: &str) -> bool {
    got.lock().unwrap().iter().any(|(k, p)| k == key && p == payload)
}

#[test]
fn render_writes_private_keys_for_their_owner_only() {
    use std::os::unix::fs::PermissionsExt as _;
    let tmp = tempfile::tempdir().unwrap();
    let out = render(tmp.path(), free_port());
    let mode = |p: &str| std::fs::metadata(out.join(p)).unwrap().permissions().mode() & 0o777;
    for key in ["ca/ca-key.pem", "base/tls/router-key.pem", "base/tls/relay-key.pem", "robot-1/tls/robot-1-key.pem"] {
        assert_eq!(mode(key), 0o600, "{key}");
    }
    assert_eq!(mode("robot-1/tls"), 0o700);
    assert_eq!(mode("robot-1/tls/robot-1.pem"), 0o644);
    // The robots get no CA key and no other robot's key.
    let robot1: Vec<String> = std::fs::read_dir(out.join("robot-1/tls"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut sorted = robot1.clone();
    sorted.sort();
    assert_eq!(sorted, ["bridge-1-key.pem", "bridge-1.pem", "ca.pem", "robot-1-key.pem", "robot-1.pem"]);
    // Rendering again into the same directory (with --force: it holds a render) keeps the site CA
    // (installed certificates stay valid).
    let ca = std::fs::read_to_string(out.join("ca/ca.pem")).unwrap();
    let cert = std::fs::read_to_string(out.join("robot-1/tls/robot-1.pem")).unwrap();
    let fleet = tmp.path().join("fleet.toml");
    let o = Command::new(bin("stmr"))
        .args(["deploy", "render"])
        .arg(&fleet)
        .arg("--out")
        .arg(&out)
        .arg("--tls")
        .arg("--force")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(out.join("ca/ca.pem")).unwrap(), ca);
    assert_ne!(std::fs::read_to_string(out.join("robot-1/tls/robot-1.pem")).unwrap(), cert);
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)] // the guard serialises whole tests: nothing in this runtime takes it
async fn only_agent_k_may_publish_cmd_k_and_strangers_cannot_connect() {
    // Not alongside the whole-run test: on a busy 2-core machine that one measures the scheduler.
    let _serial = stmr_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let out = render(tmp.path(), port);
    let log = tmp.path().join("router.log");
    let router_config = install(&out, "base", "zenoh-router.json5");
    let mut router = Reaped::spawn("stmr", &["router", "--config", router_config.to_str().unwrap()], Some(&log));
    let listening = wait_until(Duration::from_secs(30), || {
        std::fs::read_to_string(&log).unwrap_or_default().contains("stmr router listening on")
    });
    assert!(listening, "router did not start: {}", std::fs::read_to_string(&log).unwrap_or_default());
    assert!(router.wait_for(Duration::ZERO).is_none(), "router exited");

    // The relay listens to every agent's commands, as `stmr-world relay` does; bridge 0 to
    // its robot's velocity commands, as zenoh-bridge-ros2dds does.
    let relay = open(&install(&out, "base", "zenoh-client.json5")).await.expect("the relay connects");
    let (_cmds, got) = collect(&relay, &format!("stmr/{SWARM}/cmd/*")).await;
    let bridge0 = open(&install(&out, "robot-0", "zenoh-bridge-ros2dds.json5")).await.expect("bridge 0 connects");
    let (_cmd_vel, got_vel) = collect(&bridge0, "tb0/cmd_vel").await;
    let robot0 = open(&install(&out, "robot-0", "zenoh-client.json5")).await.expect("robot 0 connects");
    let robot1 = open(&install(&out, "robot-1", "zenoh-client.json5")).await.expect("robot 1 connects");

    let (cmd0, cmd1) = (format!("stmr/{SWARM}/cmd/0"), format!("stmr/{SWARM}/cmd/1"));
    // Each round, robot 1 sends its forged messages before its own command, on the same
    // session: delivery is in order, so once its own command has arrived, an allowed forgery
    // would have arrived before it. Rounds repeat until the subscriptions have propagated.
    let delivered = async {
        loop {
            robot0.put(&cmd0, "robot 0 on cmd/0").await.unwrap();
            robot1.put(&cmd0, "robot 1 on cmd/0").await.unwrap();
            robot1.put("tb0/cmd_vel", "robot 1 on tb0/cmd_vel").await.unwrap();
            // The site router lets one put per millisecond and link through on cmd/*.
            tokio::time::sleep(LINK_GAP).await;
            robot1.put(&cmd1, "robot 1 on cmd/1").await.unwrap();
            relay.put("tb0/cmd_vel", "relay on tb0/cmd_vel").await.unwrap();
            if has(&got, &cmd0, "robot 0 on cmd/0")
                && has(&got, &cmd1, "robot 1 on cmd/1")
                && has(&got_vel, "tb0/cmd_vel", "relay on tb0/cmd_vel")
            {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    };
    tokio::time::timeout(Duration::from_secs(60), delivered)
        .await
        .unwrap_or_else(|_| panic!("allowed messages not delivered: relay got {got:?}, bridge 0 got {got_vel:?}"));
    // Once more, the forged one followed by an allowed marker on the same session: a forgery the
    // router let through would have arrived before it. Sent once: a secured link loses nothing.
    robot1.put(&cmd0, "robot 1 on cmd/0").await.unwrap();
    tokio::time::sleep(LINK_GAP).await;
    robot1.put(&cmd1, "marker").await.unwrap();
    assert!(
        wait_until(Duration::from_secs(30), || has(&got, &cmd1, "marker")),
        "robot 1's marker on cmd/1 never arrived: {got:?}\nrouter:\n{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    assert!(!has(&got, &cmd0, "robot 1 on cmd/0"), "robot 1 published on cmd/0: {got:?}");
    assert!(got.lock().unwrap().iter().all(|(k, _)| k == &cmd0 || k == &cmd1), "{got:?}");
    assert!(!has(&got_vel, "tb0/cmd_vel", "robot 1 on tb0/cmd_vel"), "robot 1 drove robot 0 directly: {got_vel:?}");

    // A client with the CA but no certificate of its own, and one that trusts this site's router
    // but whose certificate (CN `robot-0`, even) comes from another site's CA, cannot open a link
    // at all: the router's own check of client certificates refuses the second.
    let no_cert = out.join("no-cert.json5");
    std::fs::write(
        &no_cert,
        format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"tls/127.0.0.1:{port}\"] }}, \
             scouting: {{ multicast: {{ enabled: false }} }}, \
             transport: {{ link: {{ tls: {{ root_ca_certificate: \"{}\" }} }} }} }}",
            out.join("base/tls/ca.pem").display()
        ),
    )
    .unwrap();
    assert!(open(&no_cert).await.is_err(), "a client without a certificate connected");
    let other = tempfile::tempdir().unwrap();
    let other_out = render(other.path(), port);
    let stranger = install(&other_out, "robot-0", "zenoh-client.json5");
    let (theirs, ours) = (other_out.join("robot-0/tls/ca.pem"), out.join("robot-0/tls/ca.pem"));
    let text = std::fs::read_to_string(&stranger).unwrap();
    assert!(text.contains(theirs.to_str().unwrap()), "{text}");
    std::fs::write(&stranger, text.replace(theirs.to_str().unwrap(), ours.to_str().unwrap())).unwrap();
    assert!(open(&stranger).await.is_err(), "robot 0 of another CA connected");
    let plain = out.join("plain.json5");
    std::fs::write(
        &plain,
        format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"tcp/127.0.0.1:{port}\"] }}, \
             scouting: {{ multicast: {{ enabled: false }} }} }}"
        ),
    )
    .unwrap();
    assert!(open(&plain).await.is_err(), "a plain TCP client connected to the TLS router");
    // And the legitimate ones are still served after the strangers were turned away.
    robot0.put(&cmd0, "after the strangers").await.unwrap();
    assert!(wait_until(Duration::from_secs(30), || has(&got, &cmd0, "after the strangers")));

    for s in [robot0, robot1, bridge0, relay] {
        s.close().await.unwrap();
    }
    assert!(router.wait_for(Duration::ZERO).is_none(), "router exited");
}

/// The whole real-robot path under the rendered ACL: relay, two agents, monitor and two fake
/// Turtlebots (each a process of its own with its robot's bridge certificate, as on a secured
/// site), each with its own identity, through the secured router.
/// Every declaration, query, reply and liveliness token the processes really use must be allowed,
/// or the run does not complete cleanly.
#[test]
fn a_relay_run_completes_under_the_rendered_access_control() {
    let _serial = stmr_tests::serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let out = render_fleet(
        tmp.path(),
        &format!(
            "swarm = \"{SWARM}\"\nrouter = \"tcp/127.0.0.1:{port}\"\nscenario = \"turtlebot-5\"\n\
             set = [\"agents=2\", \"duration=3.0\"]\n\n[[robots]]\nid = 0\nnamespace = \"/tb0\"\n\n\
             [[robots]]\nid = 1\nnamespace = \"/tb1\"\n"
        ),
    );
    let fleet = tmp.path().join("fleet.toml");
    let endpoint = format!("tls/127.0.0.1:{port}");
    let log = |name: &str| tmp.path().join(format!("{name}.log"));
    let read = |name: &str| std::fs::read_to_string(log(name)).unwrap_or_default();
    let router = install(&out, "base", "zenoh-router.json5");
    // The router logs a link that zenoh-link-tls closes on a failed write at debug level only.
    let _router = Reaped::spawn_with_env(
        "stmr",
        &["router", "--config", router.to_str().unwrap()],
        &[(
            "RUST_LOG",
            "warn,stmr=info,stmr_deploy=info,stmr_run=info,stmr_site=info,zenoh_transport::unicast::universal::link=debug",
        )],
        Some(&log("router")),
    );
    let f = fleet.to_str().unwrap();
    let fake_out = |k: u32| tmp.path().join(format!("fake-{k}"));
    let mut fakes: Vec<Reaped> = (0..2)
        .map(|k: u32| {
            let bridge = install(&out, &format!("robot-{k}"), "zenoh-bridge-ros2dds.json5");
            let (id, out) = (k.to_string(), fake_out(k));
            let args =
                ["fake-robots", "--fleet", f, "--robot", id.as_str(), "--connect", endpoint.as_str(), "--config"];
            let mut args: Vec<&str> = args.to_vec();
            args.extend([bridge.to_str().unwrap(), "--out", out.to_str().unwrap()]);
            Reaped::spawn("stmr-world", &args, Some(&log(&format!("fake-{k}"))))
        })
        .collect();
    let relay_config = install(&out, "base", "zenoh-client.json5");
    let run = tmp.path().join("run");
    let mut relay = Reaped::spawn(
        "stmr-world",
        &[
            "relay",
            "--fleet",
            f,
            "--connect",
            &endpoint,
            "--config",
            relay_config.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--start-timeout",
            "60",
            "--wait-monitor",
        ],
        Some(&log("relay")),
    );
    let mut agents: Vec<Reaped> = (0..2)
        .map(|k: u32| {
            let config = install(&out, &format!("robot-{k}"), "zenoh-client.json5");
            let id = k.to_string();
            let args = [
                "--id",
                id.as_str(),
                "--connect",
                endpoint.as_str(),
                "--swarm",
                SWARM,
                "--config",
                config.to_str().unwrap(),
            ];
            let mut args: Vec<&str> = args.to_vec();
            args.push("--exit-when-done");
            Reaped::spawn("stmr-agent", &args, Some(&log(&format!("agent-{k}"))))
        })
        .collect();
    let monitor_config = install(&out, "base", "zenoh-monitor.json5");
    let live = tmp.path().join("live.csv");
    let mut monitor = Reaped::spawn(
        "stmr-monitor",
        &[
            "--connect",
            &endpoint,
            "--swarm",
            SWARM,
            "--config",
            monitor_config.to_str().unwrap(),
            "--out",
            live.to_str().unwrap(),
            "--exit-when-done",
        ],
        Some(&log("monitor")),
    );
    let status = relay.wait_for(Duration::from_secs(120));
    assert!(status.is_some_and(|s| s.success()), "relay: {status:?}\n{}\nrouter:\n{}", read("relay"), read("router"));
    for (k, agent) in agents.iter_mut().enumerate() {
        let status = agent.wait_for(Duration::from_secs(30));
        assert!(status.is_some_and(|s| s.success()), "agent {k}: {status:?}\n{}", read(&format!("agent-{k}")));
    }
    let status = monitor.wait_for(Duration::from_secs(30));
    assert!(status.is_some_and(|s| s.success()), "monitor: {status:?}\n{}", read("monitor"));
    let summary = stmr_tests::summary(&run);
    assert_eq!(summary["ticks"], 60, "{summary}");
    // A clean run: no drops, no robot held, and no secured link closed (the patched
    // zenoh-link-tls: docs/upstream/zenoh-link-tls-race.md).
    let events = summary["runtime"]["events"].as_array().unwrap();
    assert_eq!(summary["runtime"]["dropped_total"], 0, "{}", summary["runtime"]);
    assert!(events.is_empty(), "{events:?}\nagent 0:\n{}\nrouter:\n{}", read("agent-0"), read("router"));
    assert!(!read("router").contains("handshake not complete"), "router:\n{}", read("router"));
    // The agents' and the monitor's drop counters reached the relay (queries and replies allowed).
    let drops = summary["runtime"]["drops"].as_object().map(|d| d.keys().cloned().collect::<Vec<_>>());
    assert!(
        drops.as_ref().is_some_and(|d| ["agent/0", "agent/1", "monitor"].iter().all(|p| d.contains(&(*p).to_owned()))),
        "no drop counters of the agents or the monitor in {}",
        summary["runtime"]
    );
    // Each fake robot, under its own bridge's identity, received its agent's commands through the
    // relay (and only its own robot's: one robot per process).
    for k in 0..2 {
        let commands = std::fs::read_to_string(fake_out(k).join("commands.csv")).unwrap_or_default();
        let rows: Vec<Vec<&str>> = commands.lines().skip(1).map(|l| l.split(',').collect()).collect();
        assert!(rows.iter().all(|r| r.get(1) == Some(&k.to_string().as_str())), "robot {k}'s process:\n{commands}");
        let moving = rows.iter().filter_map(|r| r.get(2)?.parse::<f64>().ok()).any(|v| v != 0.0);
        assert!(moving, "robot {k} never got a non-zero command:\n{commands}");
    }
    // The monitor followed the run.
    assert!(std::fs::read_to_string(&live).unwrap_or_default().lines().count() > 10, "{}", read("monitor"));
    for (k, fake) in fakes.iter_mut().enumerate() {
        fake.signal("TERM");
        let name = format!("fake-{k}");
        assert!(fake.wait_for(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", read(&name));
    }
}
