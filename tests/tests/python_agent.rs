//! The Python wire module (`python/stmr_wire.py`): every message both ways against the Rust
//! codec, and a real lockstep swarm in which one of the agents is the Python example agent.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use serde_json::{Value, json};
use stmr_proto::{
    AttentionEdge, AttentionReport, ClockMode, ClockTick, CmdMsg, FrameMsg, Pose, PoseFrame, StmdReport,
    VelocityCommand, decode, encode, wrap_angle,
};
use stmr_tests::{Reaped, csv_rows, free_port, python, summary};

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.trim().len()).step_by(2).map(|i| u8::from_str_radix(&s.trim()[i..i + 2], 16).unwrap()).collect()
}

/// `wire_check.py WHAT ARG`'s standard output.
fn check(interpreter: &Path, what: &str, arg: &str) -> String {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/wire_check.py");
    let o = Command::new(interpreter).arg(script).arg(what).arg(arg).output().unwrap();
    assert!(o.status.success(), "wire_check.py {what}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn python_reads_and_writes_what_the_rust_codec_writes_and_reads() {
    let py = python();
    // Integers in every varint width, negative and fractional floats.
    let pose = |agent, tick: u64, x: f64| Pose {
        agent,
        tick,
        stamp: 1.5e3,
        x,
        y: -x / 3.0,
        theta: -3.0,
        v: 0.1,
        omega: -0.25,
    };
    let frame = FrameMsg {
        run: (1 << 40) + 7,
        frame: PoseFrame {
            tick: 70_000,
            stamp: 3500.05,
            poses: vec![
                pose(0, 70_000, -1e-300),
                pose(250, 70_000, 12.5),
                pose(300, 70_000, 1e9),
                pose(70_000, 70_000, 0.1),
            ],
        },
    };
    let got: Value = serde_json::from_str(&check(&py, "decode-frame", &hex(&encode(&frame).unwrap()))).unwrap();
    assert_eq!(got["run"], frame.run);
    assert_eq!(got["frame"]["tick"], 70_000);
    for (p, q) in frame.frame.poses.iter().zip(got["frame"]["poses"].as_array().unwrap()) {
        assert_eq!(q["agent"], p.agent);
        for (k, v) in [("stamp", p.stamp), ("x", p.x), ("y", p.y), ("theta", p.theta), ("v", p.v), ("omega", p.omega)] {
            assert_eq!(q[k].as_f64().unwrap().to_bits(), v.to_bits(), "{k}");
        }
    }
    let clock = ClockTick {
        run: 9,
        tick: 251,
        stamp: 12.55,
        dt: 0.05,
        mode: ClockMode::Realtime,
        ticks: Some(1 << 33),
        finished: true,
    };
    let got: Value = serde_json::from_str(&check(&py, "decode-clock", &hex(&encode(&clock).unwrap()))).unwrap();
    assert_eq!(
        got,
        json!({"run": 9, "tick": 251, "stamp": 12.55, "dt": 0.05, "mode": "realtime", "ticks": 1u64 << 33, "finished": true})
    );

    // Python → Rust: a command with an STMD report, and a parting stop.
    let cmd = json!({
        "run": 65_536,
        "command": {"agent": 2, "tick": 40_000, "v": 0.1, "omega": -1.25},
        "attention": {"agent": 2, "tick": 40_000, "edges": [{"neighbour": 7, "weight": 1.0, "feedback": 1.25}],
                      "stmd": {"peak_flow": 0.5, "bearing": -0.75, "candidate": 7, "target": null, "switched": true, "tokens": 0.5}},
    });
    let bytes = unhex(&check(&py, "encode-cmd", &cmd.to_string()));
    let rust: CmdMsg = decode(&bytes).unwrap();
    let want = CmdMsg {
        run: 65_536,
        command: VelocityCommand { agent: 2, tick: 40_000, v: 0.1, omega: -1.25 },
        attention: Some(AttentionReport {
            agent: 2,
            tick: 40_000,
            edges: vec![AttentionEdge { neighbour: 7, weight: 1.0, feedback: 1.25 }],
            stmd: Some(StmdReport {
                peak_flow: 0.5,
                bearing: -0.75,
                candidate: Some(7),
                target: None,
                switched: true,
                tokens: 0.5,
            }),
        }),
    };
    assert_eq!(rust, want);
    // Byte for byte: what Rust writes, Python writes again.
    assert_eq!(bytes, encode(&want).unwrap());
    let stop = CmdMsg::stop(3, 1, 5);
    assert_eq!(unhex(&check(&py, "recode-cmd", &hex(&encode(&stop).unwrap()))), encode(&stop).unwrap());
    // Another protocol version is refused, as the Rust codec refuses it.
    let mut old = encode(&frame).unwrap();
    old[0] = 7;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/wire_check.py");
    let o = Command::new(&py).arg(script).arg("decode-frame").arg(hex(&old)).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("protocol version 7"));
}

#[test]
fn a_python_agent_steers_one_agent_of_a_real_lockstep_swarm() {
    let py = python();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let out = tmp.path().join("run");
    let log = |name: &str| tmp.path().join(format!("{name}.log"));
    let _router = Reaped::spawn("stmr", &["router", "--listen", &endpoint], Some(&log("router")));
    let mut world = Reaped::spawn(
        "stmr-world",
        &[
            "--scenario",
            "default",
            "--set",
            "agents=3",
            "--set",
            "duration=5",
            "--connect",
            &endpoint,
            "--out",
            out.to_str().unwrap(),
        ],
        Some(&log("world")),
    );
    let _agents: Vec<Reaped> = (0..2)
        .map(|id| {
            Reaped::spawn(
                "stmr-agent",
                &["--id", &id.to_string(), "--connect", &endpoint, "--exit-when-done"],
                Some(&log(&format!("agent-{id}"))),
            )
        })
        .collect();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../python/example_agent.py");
    let mut python_agent = Reaped::spawn_program(
        &py,
        &[script, "--connect", &endpoint, "--id", "2", "--gain", "0.5"],
        &[],
        Some(&log("python-agent")),
    );
    let status = world.wait_for(Duration::from_secs(120)).expect("the world did not finish");
    assert!(status.success(), "{}", std::fs::read_to_string(log("world")).unwrap_or_default());
    assert!(
        python_agent.wait_for(Duration::from_secs(20)).is_some_and(|s| s.success()),
        "the Python agent did not leave with the run"
    );
    let said = std::fs::read_to_string(log("python-agent")).unwrap();
    assert!(said.contains("\"frames_answered\": 101"), "{said}");
    let s = summary(&out);
    assert_eq!((s["healthy"].as_bool(), s["ticks"].as_u64()), (Some(true), Some(100)), "{s}");
    // Agent 2 turned as the Python law says: at tick k + 1 it moves with the ω decided from the
    // tick-k poses, ω = 0.5·wrap(bearing of the others' centroid − θ), within ±2.84 rad/s.
    let rows = csv_rows(&out.join("trajectories.csv"));
    let at = |tick: usize, agent: usize| &rows[tick * 3 + agent];
    for k in 0..100 {
        let others: Vec<&Vec<f64>> = (0..2).map(|a| at(k, a)).collect();
        let (cx, cy) = (others.iter().map(|r| r[3]).sum::<f64>() / 2.0, others.iter().map(|r| r[4]).sum::<f64>() / 2.0);
        let me = at(k, 2);
        let want = (0.5 * wrap_angle((cy - me[4]).atan2(cx - me[3]) - me[5])).clamp(-2.84, 2.84);
        let got = at(k + 1, 2)[7];
        assert!((got - want).abs() < 1e-12, "tick {}: ω {got}, the law {want}", k + 1);
    }
}
