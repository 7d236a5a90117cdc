//! Hostile input on every key of a running swarm: random bytes, truncated and oversized payloads,
//! other protocol versions, trailing bytes, NaN numbers, ids that do not match their key. No
//! process dies, the lockstep run stays bit-identical to the in-process simulator, and every
//! process counts what it dropped: the world's, the agents' and the monitor's counts all reach
//! `summary.json` and the run log.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_net::ZenohArgs;
use stmr_proto::codec::{MAX_PAYLOAD, PROTOCOL_VERSION};
use stmr_proto::keys::{Key, Swarm};
use stmr_proto::{AttentionEdge, AttentionReport, CmdMsg, DropCounts, VelocityCommand, encode};
use stmr_tests::{Reaped, assert_same_run, free_port, sim, summary};

/// Payloads that must all be rejected, whatever key they land on.
fn hostile(rng: &mut ChaCha8Rng) -> Vec<Vec<u8>> {
    let command = VelocityCommand { agent: 1, tick: 3, v: 0.1, omega: 0.2 };
    let cmd = encode(&CmdMsg { run: 1, command, attention: None }).unwrap();
    let mut out = vec![
        Vec::new(),
        vec![PROTOCOL_VERSION],
        cmd[..cmd.len() - 3].to_vec(),
        [cmd.as_slice(), &[0, 0]].concat(),
        [&[PROTOCOL_VERSION + 7][..], &cmd[1..]].concat(),
        vec![PROTOCOL_VERSION, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
    ];
    // A command with NaN, written past the encoder's own validation: ω is the last 8 bytes
    // before the (empty) report's tag.
    let mut nan = cmd.clone();
    let n = nan.len();
    nan[n - 9..n - 1].copy_from_slice(&f64::NAN.to_le_bytes());
    out.push(nan);
    // Random bytes that do not start with the protocol version (so they can never decode).
    for _ in 0..20 {
        let len = rng.random_range(1..200usize);
        let mut b: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        if b[0] == PROTOCOL_VERSION {
            b[0] = PROTOCOL_VERSION + 1;
        }
        out.push(b);
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_every_key_is_counted_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let (out, log) = (tmp.path().join("run"), tmp.path().join("up.log"));
    let mut up = Reaped::spawn(
        "stmr",
        &[
            "up",
            "turtlebot-5",
            "--seconds",
            "6",
            "--seed",
            "5",
            "--port",
            &port.to_string(),
            "--out",
            out.to_str().unwrap(),
            // The flood (about 100,000 payloads a second) goes through the world, which hosts
            // the router: on a loaded 2-core machine in a debug build it can hold a tick for
            // seconds. Identity needs every agent to answer every tick, however slowly, so the
            // lockstep deadline is no part of what this test measures.
            "--deadline-ms",
            "20000",
            // What the processes themselves refuse, each payload: the router's per-link limit
            // would let only a sample of this flood through (tests/link_limit.rs tests it).
            "--link-limit",
            "0",
        ],
        Some(&log),
    );
    let session = zenoh::open(
        ZenohArgs::client(&format!("tcp/127.0.0.1:{port}"), "default").config(stmr_net::Mode::Client).unwrap(),
    )
    .await
    .unwrap();
    let swarm = Swarm::default();
    let mut keys: Vec<String> = [Key::Frame, Key::Clock, Key::Scenario, Key::Report, Key::Pose(0), Key::Pose(77)]
        .into_iter()
        .chain((0..6).map(Key::Cmd))
        .map(|k| swarm.key(k))
        .collect();
    keys.extend([
        "stmr/default/cmd/99".to_owned(),
        "stmr/default/nonsense".to_owned(),
        "stmr/default/cmd/x".to_owned(),
    ]);
    // Well-formed messages that lie: another agent's id under cmd/1, an edge to a nobody, a
    // command of another run.
    let liar =
        encode(&CmdMsg { run: 1, command: VelocityCommand { agent: 3, tick: 0, v: 0.2, omega: 2.0 }, attention: None })
            .unwrap();
    let ghost = encode(&CmdMsg {
        run: 1,
        command: VelocityCommand { agent: 1, tick: 0, v: 0.2, omega: 2.0 },
        attention: Some(AttentionReport {
            agent: 1,
            tick: 0,
            edges: vec![AttentionEdge { neighbour: 999, weight: 1.0, feedback: 1.0 }],
            stmd: None,
        }),
    })
    .unwrap();
    let stray = encode(&CmdMsg {
        run: 12345,
        command: VelocityCommand { agent: 2, tick: 1, v: 0.2, omega: 2.0 },
        attention: None,
    })
    .unwrap();
    let huge = vec![PROTOCOL_VERSION; MAX_PAYLOAD + 1];
    // An agent id outside the swarm announcing itself.
    let _intruder = session.liveliness().declare_token(swarm.key(Key::AliveAgent(42))).await.unwrap();
    // Lying drop counters: garbage for a real agent, well-formed counts for an agent that does not
    // exist. The world and the monitor count both and keep the real agent's own answer. They are
    // served from a second, quiet session: replies from the flooding one would wait behind its
    // own flood and could miss the world's 2 s query at the end.
    let quiet = zenoh::open(
        ZenohArgs::client(&format!("tcp/127.0.0.1:{port}"), "default").config(stmr_net::Mode::Client).unwrap(),
    )
    .await
    .unwrap();
    let garbage_key = swarm.key(Key::AgentDrops(1));
    let _fake_drops = quiet
        .declare_queryable(garbage_key.clone())
        .callback(move |q| {
            let _ = zenoh::Wait::wait(q.reply(garbage_key.as_str(), vec![PROTOCOL_VERSION + 3, 1, 2]));
        })
        .await
        .unwrap();
    let ghost_key = swarm.key(Key::AgentDrops(77));
    let ghost_counts = encode(&DropCounts { counts: vec![("frame/decode".into(), 1_000_000)] }).unwrap();
    let _ghost_drops = quiet
        .declare_queryable(ghost_key.clone())
        .callback(move |q| {
            let _ = zenoh::Wait::wait(q.reply(ghost_key.as_str(), ghost_counts.clone()));
        })
        .await
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut sent = 0u64;
    let mut rounds = 0u32;
    while up.0.try_wait().unwrap().is_none() && rounds < 2000 {
        for key in &keys {
            for payload in hostile(&mut rng) {
                session.put(key.as_str(), payload).await.unwrap();
                sent += 1;
            }
        }
        session.put(swarm.key(Key::Cmd(1)), liar.clone()).await.unwrap();
        session.put(swarm.key(Key::Cmd(1)), ghost.clone()).await.unwrap();
        session.put(swarm.key(Key::Cmd(2)), stray.clone()).await.unwrap();
        if rounds.is_multiple_of(50) {
            session.put(swarm.key(Key::Cmd(0)), huge.clone()).await.unwrap();
        }
        sent += 3;
        rounds += 1;
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert!(rounds > 3, "the run ended before the flood started");
    let status = tokio::task::spawn_blocking(move || {
        let s = up.wait_for(Duration::from_secs(120));
        (s, up)
    })
    .await
    .unwrap();
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.0.is_some_and(|s| s.success()), "stmr up failed under garbage ({sent} payloads sent):\n{text}");
    session.close().await.unwrap();
    let _ = quiet.close().await;

    let local = tmp.path().join("sim");
    sim(&["turtlebot-5", "--set", "duration=6", "--seed", "5"], &local);
    let s = summary(&out);
    let events: Vec<_> = s["runtime"]["events"].as_array().unwrap().iter().filter(|e| e["kind"] != "joined").collect();
    assert!(events.is_empty(), "agents were disturbed: {events:?}");
    assert_same_run(&out, &local);
    let drops = &s["runtime"]["drops"];
    let total: u64 = drops
        .as_object()
        .unwrap()
        .values()
        .flat_map(|counts| counts.as_object().unwrap().values().map(|n| n.as_u64().unwrap()))
        .sum();
    assert_eq!(s["runtime"]["dropped_total"].as_u64(), Some(total), "{drops}");
    assert!(total > 100, "{drops}");
    for reason in [
        "cmd/decode",
        "cmd/version",
        "cmd/trailing",
        "cmd/invalid",
        "cmd/id-mismatch",
        "cmd/unknown-agent",
        "cmd/unknown-neighbour",
        "cmd/other-run",
        "alive/unknown-agent",
        "drops/version",
        "drops/unknown-agent",
    ] {
        assert!(drops["world"][reason].as_u64().is_some_and(|n| n > 0), "no {reason} drop counted: {drops}");
    }
    // Only agents and the monitor hear the frame key; only the monitor (of those two) hears
    // commands. Every round sent 21 payloads with a wrong version byte to the frame key.
    let on_frame = u64::from(rounds) * 21;
    for process in (0..5).map(|k| format!("agent/{k}")).chain(["monitor".to_owned()]) {
        for reason in ["frame/version", "frame/decode"] {
            let n = drops[&process][reason].as_u64().unwrap_or(0);
            assert!(n > 0, "{process} counted no {reason}: {drops}");
        }
        let n = drops[&process]["frame/version"].as_u64().unwrap();
        assert!(n <= on_frame, "{process}: {n} frame/version drops of {on_frame} sent");
    }
    for reason in ["cmd/decode", "cmd/other-run"] {
        assert!(drops["monitor"][reason].as_u64().is_some_and(|n| n > 0), "monitor counted no {reason}: {drops}");
    }
    // The world hears its frame key only for forgeries of its own run: garbage is the agents'.
    assert!(drops["world"].get("frame/version").is_none(), "{drops}");
    assert!(drops.get("agent/77").is_none(), "{drops}");
    assert!(total < 1_000_000, "the ghost's counts were taken: {drops}");
    // The run log has them too: the report recomputed from it lists the agents' drops.
    let report = std::fs::read_to_string(out.join("report/report.md")).unwrap();
    assert!(report.contains("- agent/3: frame/version: "), "{report}");
    assert!(report.contains("- world: cmd/decode: "), "{report}");
}
