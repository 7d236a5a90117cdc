//! Runs and live swarms in Foxglove, read by code that is not ours: a recorded run exported to
//! MCAP and read back with the reference Python `mcap` reader, and a live monitor's Foxglove
//! WebSocket server read by a plain Python WebSocket client.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use stmr_tests::{Reaped, bin, free_port, python, serial, summary, wait_until};

fn run_python(script: &str, args: &[&str]) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("python").join(script);
    let o = Command::new(python()).arg(&path).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{script}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

#[test]
fn a_recorded_run_exports_to_an_mcap_file_that_the_reference_reader_reads() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    // A distributed run, so that there are events (each agent's `joined`) besides the ticks.
    let run = tmp.path().join("run");
    let port = free_port().to_string();
    let o = Command::new(bin("stmr"))
        .args(["up", "paper-sim-20", "--set", "agents=4", "--set", "duration=2", "--port", &port, "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sum = summary(&run);
    let (ticks, events) = (sum["ticks"].as_u64().unwrap() + 1, sum["runtime"]["events"].as_array().unwrap().len());
    assert!(events >= 4, "{sum}");
    let mcap = tmp.path().join("run.mcap");
    let o = Command::new(bin("stmr-monitor")).arg("export").arg(&run).arg("--mcap").arg(&mcap).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let read = run_python("read_mcap.py", &[mcap.to_str().unwrap()]);
    let ch = &read["channels"];
    for (topic, schema, count) in [
        ("/stmr/scene", Some("foxglove.SceneUpdate"), ticks),
        ("/stmr/metrics", None, ticks),
        ("/stmr/events", Some("foxglove.Log"), events as u64),
    ] {
        assert_eq!(ch[topic]["messages"].as_u64(), Some(count), "{topic}: {read}");
        assert_eq!(ch[topic]["message_encoding"], "protobuf", "{topic}: {read}");
        assert_eq!(ch[topic]["schema_encoding"], "protobuf", "{topic}: {read}");
        if let Some(schema) = schema {
            assert_eq!(ch[topic]["schema"], schema, "{read}");
        }
    }
    assert_eq!(read["messages"].as_u64(), Some(2 * ticks + events as u64));
    // In simulated time: tick 0 at 0, the last at the run's duration.
    assert_eq!(read["start_ns"].as_u64(), Some(0), "{read}");
    assert_eq!(read["end_ns"].as_u64(), Some(2_000_000_000), "{read}");
    // An existing file is not overwritten without --force.
    let o = Command::new(bin("stmr-monitor")).arg("export").arg(&run).arg("--mcap").arg(&mcap).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--force"));
}

#[test]
fn a_live_monitor_serves_the_swarm_to_a_foxglove_websocket_client() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let fox = free_port().to_string();
    let run = tmp.path().join("run");
    let log = tmp.path().join("up.log");
    let mut up = Reaped::spawn(
        "stmr",
        &[
            "up",
            "turtlebot-5",
            "--realtime",
            "--seconds",
            "10",
            "--port",
            &port.to_string(),
            "--out",
            run.to_str().unwrap(),
        ],
        Some(&log),
    );
    let mlog = tmp.path().join("monitor.log");
    let _monitor = Reaped::spawn(
        "stmr-monitor",
        &["--connect", &endpoint, "--plain", "--foxglove", &fox, "--scenario-timeout", "30"],
        Some(&mlog),
    );
    let ready = wait_until(Duration::from_secs(30), || {
        std::fs::read_to_string(&mlog).unwrap_or_default().contains("Foxglove WebSocket connection")
    });
    assert!(ready, "{}", std::fs::read_to_string(&mlog).unwrap_or_default());
    let got = run_python("foxglove_ws.py", &[&format!("ws://127.0.0.1:{fox}"), "3"]);
    assert_eq!(got["server"], "stmr-monitor", "{got}");
    assert_eq!(got["channels"]["/stmr/scene"]["schema"], "foxglove.SceneUpdate", "{got}");
    assert_eq!(got["channels"]["/stmr/scene"]["encoding"], "protobuf", "{got}");
    // 20 ticks a second for about three seconds: every tick's scene and metrics.
    for topic in ["/stmr/scene", "/stmr/metrics"] {
        let n = got["messages"][topic].as_u64().unwrap();
        assert!(n >= 30, "{topic}: {n} messages in 3 s: {got}");
    }
    let status = up.wait_for(Duration::from_secs(60));
    assert!(status.is_some_and(|s| s.success()), "{}", std::fs::read_to_string(&log).unwrap_or_default());
}
