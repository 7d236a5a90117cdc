//! The live monitor: a snapshot on demand (`--once --json`), the `monitor/report` queryable
//! answered to a Python Zenoh client (the `eclipse-zenoh` package), and a monitor killed and
//! restarted mid-run without disturbing the run.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::process::Command;
use std::time::Duration;

use stmr_tests::{Reaped, bin, children, free_port, python, serial, signal, summary, wait_until};

fn once(endpoint: &str) -> serde_json::Value {
    let o = Command::new(bin("stmr-monitor"))
        .args(["--once", "--json", "--connect", endpoint, "--scenario-timeout", "30"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

#[test]
fn the_monitor_answers_python_and_survives_being_killed_and_restarted() {
    let _serial = serial();
    // Before the run starts: on a fresh machine this installs the Python environment, which can
    // take longer than the run lasts.
    let interpreter = python();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let (out, log) = (tmp.path().join("run"), tmp.path().join("up.log"));
    let mut up = Reaped::spawn(
        "stmr",
        &[
            "up",
            "turtlebot-5",
            "--realtime",
            "--seconds",
            "12",
            "--port",
            &port.to_string(),
            "--out",
            out.to_str().unwrap(),
        ],
        Some(&log),
    );
    let monitor_pid = || children(up.pid()).into_iter().find(|(_, c)| c.contains("stmr-monitor")).map(|(p, _)| p);
    assert!(wait_until(Duration::from_secs(30), || monitor_pid().is_some()));

    // A snapshot on demand.
    let snap = once(&endpoint);
    assert_eq!((snap["scenario"].as_str(), snap["agents"].as_u64()), (Some("turtlebot-5"), Some(5)));
    assert!(snap["tick"].as_u64().is_some() && snap["lambda2_union"].as_f64().is_some(), "{snap}");
    // It came from the run's own monitor, which has watched since tick 0, not from a monitor
    // that joined just now.
    assert_eq!(snap["since_tick"].as_u64(), Some(0), "{snap}");

    // The queryable, from Python.
    let python = || {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/query_report.py");
        let o = Command::new(&interpreter).arg(script).arg(&endpoint).output().unwrap();
        assert!(
            o.status.success(),
            "python client: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let py = python();
    assert_eq!(py["swarm"], "default");
    assert_eq!(py["live_agents"], 5, "{py}");
    assert!(py["polarisation"].as_f64().is_some_and(|p| (0.0..=1.0).contains(&p)), "{py}");
    // The monitor asks every process for its drop counters once a second: soon the world and all
    // five agents have answered.
    let mut py = py;
    let everyone = |py: &serde_json::Value| {
        ["world", "monitor", "agent/0", "agent/1", "agent/2", "agent/3", "agent/4"]
            .iter()
            .all(|p| py["drops"][p].is_object())
    };
    assert!(
        wait_until(Duration::from_secs(10), || {
            py = python();
            everyone(&py)
        }),
        "{py}"
    );
    assert_eq!(py["dropped"], 0, "{py}");

    // Kill the monitor; start another; it picks the live view up again.
    let before = snap["tick"].as_u64().unwrap();
    signal(monitor_pid().unwrap(), "KILL");
    let second = Reaped::spawn("stmr-monitor", &["--connect", &endpoint], Some(&tmp.path().join("monitor2.log")));
    let snap = once(&endpoint);
    assert!(snap["tick"].as_u64().unwrap() > before, "{snap}");
    let status = up.wait_for(Duration::from_secs(60)).expect("stmr up did not finish");
    drop(second);
    // stmr up reports its killed monitor, but the run itself is complete and undisturbed.
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(status.code(), Some(1), "{text}");
    assert!(text.contains("monitor: signal: 9"), "{text}");
    let s = summary(&out);
    assert_eq!(s["ticks"].as_u64(), Some(240));
    let lost = s["runtime"]["events"].as_array().unwrap().iter().filter(|e| e["kind"] == "lost").count();
    assert_eq!(lost, 0, "{}", s["runtime"]["events"]);
    let o = Command::new(bin("stmr-monitor")).arg("report").arg(&out).arg("--force").output().unwrap();
    assert!(o.status.success(), "the world's log is complete: {}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(out.join("report/metrics.csv")).unwrap(), std::fs::read(out.join("metrics.csv")).unwrap());
}
