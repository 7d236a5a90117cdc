//! Nothing listening must never mean silence: a client with no router says where it tried and
//! gives up after its connect timeout; with a router but no world, agents and monitors say what
//! they wait for, and give up after their scenario timeout with a line that says so.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::process::{Command, Output};
use std::time::{Duration, Instant};

use stmr_tests::{Reaped, bin, free_port, wait_until};

/// Run `name` with `args` to its end, killing it after `limit`.
fn run(name: &str, args: &[&str], limit: Duration) -> (Output, Duration) {
    let start = Instant::now();
    let child = Command::new(bin(name))
        .args(args)
        .env("NO_COLOR", "1")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let guard = std::thread::spawn(move || {
        std::thread::sleep(limit);
        let _ = Command::new("kill").arg("-KILL").arg(pid.to_string()).status();
    });
    let out = child.wait_with_output().unwrap();
    drop(guard);
    (out, start.elapsed())
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn without_a_router_clients_say_so_and_stop_after_their_connect_timeout() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("default.toml");
    std::fs::write(&scenario, stmr_config::builtin::BUILTIN[0].1).unwrap();
    let out = tmp.path().join("run");
    let (scenario, out) = (scenario.to_str().unwrap(), out.to_str().unwrap());
    let up_out = tmp.path().join("up");
    let up_out = up_out.to_str().unwrap();
    let cases: [(&str, Vec<&str>); 4] = [
        ("stmr", vec!["up", "default", "--connect", &endpoint, "--connect-timeout", "1", "--out", up_out]),
        ("stmr-agent", vec!["--id", "0", "--connect", &endpoint, "--connect-timeout", "1"]),
        ("stmr-monitor", vec!["--once", "--connect", &endpoint, "--connect-timeout", "1"]),
        ("stmr-world", vec!["--scenario", scenario, "--out", out, "--connect", &endpoint, "--connect-timeout", "1"]),
    ];
    for (name, args) in cases {
        let (o, took) = run(name, &args, Duration::from_secs(20));
        let text = stderr(&o);
        assert!(!o.status.success(), "{name} succeeded without a router: {text}");
        assert!(took < Duration::from_secs(15), "{name} took {took:?}: {text}");
        assert!(text.contains(&format!("no router answered at {endpoint} within 1 s")), "{name}: {text}");
    }
    assert!(!std::path::Path::new(up_out).exists(), "a start that found no router leaves nothing behind");
}

#[test]
fn with_a_router_but_no_world_agents_and_monitors_say_what_they_wait_for() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let _router = Reaped::spawn("stmr", &["router", "--listen", &endpoint], None);
    assert!(wait_until(Duration::from_secs(10), || std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()));
    for (name, args) in [
        ("stmr-agent", vec!["--id", "0", "--connect", &endpoint, "--scenario-timeout", "6", "--swarm", "lonely"]),
        ("stmr-monitor", vec!["--once", "--connect", &endpoint, "--scenario-timeout", "6", "--swarm", "lonely"]),
    ] {
        let (o, took) = run(name, &args, Duration::from_secs(30));
        let text = stderr(&o);
        assert!(!o.status.success(), "{name}: {text}");
        assert!(took < Duration::from_secs(20), "{name} took {took:?}: {text}");
        assert!(text.contains("waiting for the world's scenario (swarm lonely)"), "{name}: {text}");
        assert!(text.contains("still waiting for the world on swarm lonely"), "{name}: {text}");
        assert!(text.contains("no world answered on stmr/lonely/world/scenario"), "{name}: {text}");
        assert!(!text.contains('\u{1b}'), "{name}: colour codes in redirected output: {text:?}");
    }
}

#[test]
fn stmr_up_on_a_port_already_taken_says_so_at_once_for_both_router_placements() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let tmp = tempfile::tempdir().unwrap();
    for router in ["world", "launcher"] {
        let out = tmp.path().join(router);
        let args = [
            "up",
            "turtlebot-5",
            "--seconds",
            "2",
            "--port",
            &port,
            "--router",
            router,
            "--out",
            out.to_str().unwrap(),
        ];
        let (o, took) = run("stmr", &args, Duration::from_secs(60));
        let err = stderr(&o);
        assert!(!o.status.success(), "{router}: {err}");
        assert!(took < Duration::from_secs(20), "{router}: took {took:?}: {err}");
        assert!(err.contains(&format!("127.0.0.1:{port}")) && err.contains("in use"), "{router}: {err}");
        // One line of its own, without Zenoh's source locations.
        assert!(!err.contains(".cargo/registry"), "{router}: {err}");
    }
    drop(taken);
}

#[test]
fn a_start_that_fails_before_its_first_tick_leaves_a_directory_the_retry_takes() {
    let tmp = tempfile::tempdir().unwrap();
    // The port is taken: the world cannot host the router, and `stmr up --port` gives up.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let out = tmp.path().join("run");
    let args = ["up", "default", "--seconds", "1", "--no-monitor", "--out", out.to_str().unwrap()];
    let (o, _) = run("stmr", &[&args[..], &["--port", &port]].concat(), Duration::from_secs(60));
    assert!(!o.status.success(), "{}", stderr(&o));
    // What is left, if anything, is a failed start's (its logs say why), which the retry takes
    // without --force.
    let free = free_port().to_string();
    let (o, _) = run("stmr", &[&args[..], &["--port", &free]].concat(), Duration::from_secs(120));
    assert!(o.status.success(), "the retry was refused: {}", stderr(&o));
    assert!(out.join("summary.json").is_file());
    drop(taken);
    // Without --out, a failed start leaves no run directory that hides the next one.
    let here = tmp.path().join("here");
    std::fs::create_dir(&here).unwrap();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let o = Command::new(bin("stmr"))
        .current_dir(&here)
        .args(["up", "default", "--seconds", "1", "--no-monitor", "--port", &port])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let o = Command::new(bin("stmr"))
        .current_dir(&here)
        .args(["up", "default", "--seconds", "1", "--no-monitor", "--port", &free_port().to_string()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(here.join("runs/default-1/summary.json").is_file(), "the retry went elsewhere");
}

#[test]
fn agents_started_by_hand_say_when_the_world_finished_and_that_they_stay() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let tmp = tempfile::tempdir().unwrap();
    let _router = Reaped::spawn("stmr", &["router", "--listen", &endpoint], None);
    assert!(wait_until(Duration::from_secs(10), || std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()));
    // The several-machine recipe: a world, and agents without --exit-when-done.
    let logs: Vec<_> = (0..2).map(|i| tmp.path().join(format!("agent-{i}.log"))).collect();
    let _agents: Vec<Reaped> = (0..2)
        .map(|i| Reaped::spawn("stmr-agent", &["--id", &i.to_string(), "--connect", &endpoint], Some(&logs[i])))
        .collect();
    let out = tmp.path().join("run");
    let world =
        ["default", "--set", "agents=2", "--set", "duration=1", "--connect", &endpoint, "--out", out.to_str().unwrap()];
    let (o, _) = run("stmr-world", &world, Duration::from_secs(60));
    assert!(o.status.success(), "{}", stderr(&o));
    for log in &logs {
        let said = wait_until(Duration::from_secs(10), || {
            std::fs::read_to_string(log)
                .is_ok_and(|t| t.contains("the world finished its run; staying for the next one"))
        });
        assert!(said, "{}", std::fs::read_to_string(log).unwrap_or_default());
    }
}
