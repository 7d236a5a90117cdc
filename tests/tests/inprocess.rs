//! Whole swarms inside the test process: a router, the world, N agents and a monitor, each on
//! its own Zenoh session (as separate processes would be), all driven by the runtime libraries
//! (`stmr_world::runtime`, `stmr_agent::runtime`, `stmr_monitor::live`) with shutdown futures the
//! test holds. Each test has its own loopback port, multicast scouting off.
//!
//! What needs real processes (kill -9, SIGTERM, no orphans) stays in `processes.rs`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::time::Duration;

use stmr_agent::runtime::{self as agent, ScenarioSource};
use stmr_config::Scenario;
use stmr_proto::codec::PROTOCOL_VERSION;
use stmr_proto::keys::Key;
use stmr_rundir::metrics_csv::MetricsWriter;
use stmr_tests::{assert_same_run, serial};
use stmr_world::runtime::Clock;

mod common;
use common::*;

/// The live monitor's rows as `metrics.csv` bytes.
fn csv(rows: &[stmr_metrics::MetricsRow]) -> Vec<u8> {
    let mut w = MetricsWriter::new(Vec::new()).unwrap();
    for r in rows {
        w.write_row(r).unwrap();
    }
    w.finish().unwrap()
}

fn simulate(scenario: &Scenario, dir: &Path) -> PathBuf {
    // Two threads: swarms of 64 or more share one grid and decide in parallel.
    stmr_run::simulate::simulate_to_dir(scenario, dir, 2, |_| {}).unwrap();
    dir.to_path_buf()
}

// The guard serialises whole tests, each on a runtime of its own: no task of this runtime
// ever waits for it.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lockstep_swarm_in_one_process_is_bit_identical_to_the_simulator() {
    // Its 72-agent case takes both cores of a small machine for seconds: no real-time swarm
    // may run beside it.
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    // The Turtlebot case perceives through noise and latency too, which must be as deterministic
    // over Zenoh as in the simulator.
    let cases = [
        scenario("turtlebot-5", &["sensing.position_noise=0.02", "sensing.latency=0.1", "sensing.seed=3", "seed=2"]),
        scenario("paper-sim-20", &["duration=5", "seed=1"]),
        // Large enough for the grid renderer: each agent builds its own grid, the simulator
        // one for all (and decides on two threads).
        scenario("default", &["agents=72", "initial.side=5.7", "duration=1.5", "seed=4"]),
    ];
    for s in cases {
        let net = Net::new().await;
        let out = tmp.path().join(format!("{}-net", s.name));
        let swarm = LocalSwarm::start(&net, &s, &out, Clock::Lockstep { deadline: Duration::from_secs(20) }).await;
        let (summary, seen) = swarm.finish().await;
        let summary = summary.unwrap();
        let local = simulate(&s, &tmp.path().join(format!("{}-sim", s.name)));
        assert_same_run(&out, &local);
        assert_eq!(csv(&seen.rows), std::fs::read(local.join("metrics.csv")).unwrap(), "{}: the live monitor", s.name);
        let runtime = summary.runtime.unwrap();
        let events: Vec<_> = runtime.events.iter().filter(|e| e.kind != "joined").collect();
        assert!(events.is_empty(), "{events:?}");
        assert_eq!(runtime.dropped_total, 0, "{:?}", runtime.drops);
        assert_eq!(seen.view.live, s.agents as usize);
    }
}

// The guard serialises whole tests, each on a runtime of its own: no task of this runtime
// ever waits for it.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_agent_that_leaves_is_stopped_and_one_that_comes_back_rejoins() {
    // A real-time run: its ticks must not wait for another test's swarm.
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &["duration=6"]);
    let out = tmp.path().join("run");
    let mut swarm = LocalSwarm::start(&net, &s, &out, Clock::Realtime { watchdog: Duration::from_millis(500) }).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert_eq!(swarm.agents[2].take().unwrap().stop().await, agent::Ended::Shutdown);
    tokio::time::sleep(Duration::from_secs(1)).await;
    swarm.agents[2] = Some(start_agent(&net, 2).await);
    let summary = swarm.finish().await.0.unwrap();
    let events = summary.runtime.unwrap().events;
    let of_2: Vec<&str> = events.iter().filter(|e| e.agent == 2).map(|e| e.kind.as_str()).collect();
    assert_eq!(of_2, ["joined", "lost", "rejoined"], "{events:?}");
    assert!(events.iter().all(|e| e.agent == 2 || e.kind == "joined"), "{events:?}");
    let (lost, back) = (events[events.len() - 2].tick, events[events.len() - 1].tick);
    assert!(lost > 20 && back > lost + 10, "{events:?}");
    // While it was gone its robot stood still; once back it moved again.
    let text = std::fs::read_to_string(out.join("trajectories.csv")).unwrap();
    let speed_of_2 = |tick: u64| -> f64 {
        let row =
            text.lines().find(|l| l.starts_with(&format!("{tick},")) && l.split(',').nth(2) == Some("2")).unwrap();
        row.split(',').nth(6).unwrap().parse().unwrap()
    };
    assert_eq!(speed_of_2(lost + 2), 0.0);
    assert_eq!(speed_of_2(back - 1), 0.0);
    assert!(speed_of_2(summary.ticks) > 0.0, "agent 2 moves again after rejoining");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_is_counted_by_whoever_hears_it_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &["duration=4", "seed=5"]);
    let out = tmp.path().join("run");
    let swarm = LocalSwarm::start(&net, &s, &out, Clock::Lockstep { deadline: Duration::from_secs(20) }).await;
    let hostile = net.session().await;
    let (frame, cmd, other) = (net.swarm.key(Key::Frame), net.swarm.key(Key::Cmd(1)), net.swarm.key(Key::Cmd(3)));
    let mut sent = 0u32;
    while !swarm.world.task.is_finished() && sent < 500 {
        hostile.put(&frame, vec![PROTOCOL_VERSION + 1, 1, 2, 3]).await.unwrap();
        hostile.put(&cmd, vec![PROTOCOL_VERSION, 0xFF]).await.unwrap();
        hostile.put(&other, vec![PROTOCOL_VERSION - 1, 0xFF]).await.unwrap();
        sent += 1;
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let (summary, seen) = swarm.finish().await;
    let summary = summary.unwrap();
    hostile.close().await.unwrap();
    assert!(sent > 5, "the run ended before the garbage started");
    assert_same_run(&out, &simulate(&s, &tmp.path().join("sim")));
    let drops = summary.runtime.unwrap().drops;
    let world = &drops["world"];
    assert!(world.get("cmd/decode").copied().unwrap_or(0) > 0, "{drops:?}");
    assert!(world.get("cmd/version").copied().unwrap_or(0) > 0, "{drops:?}");
    assert!(!world.keys().any(|k| k.starts_with("frame/")), "the world does not hear frames: {drops:?}");
    for id in 0..s.agents {
        let mine = &drops[&format!("agent/{id}")];
        assert!(mine.get("frame/version").copied().unwrap_or(0) > 0, "agent {id}: {drops:?}");
        assert!(!mine.keys().any(|k| k.starts_with("cmd/")), "agents do not hear commands: {drops:?}");
    }
    let monitor_drops = &seen.view.drops["monitor"];
    assert!(monitor_drops.get("frame/version").copied().unwrap_or(0) > 0, "{:?}", seen.view.drops);
    assert!(monitor_drops.get("cmd/decode").copied().unwrap_or(0) > 0, "{:?}", seen.view.drops);
    assert!(monitor_drops.get("cmd/version").copied().unwrap_or(0) > 0, "{:?}", seen.view.drops);
}

// A real-time run: its ticks must not wait for another test's swarm (the guard serialises whole
// tests, each on a runtime of its own).
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_ticks_do_no_more_than_their_own_ticks_worth_of_harm() {
    use stmr_proto::{AttentionReport, CmdMsg, FrameMsg, PoseFrame, VelocityCommand, decode, encode};
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &["duration=6"]);
    let out = tmp.path().join("run");
    let swarm = LocalSwarm::start(&net, &s, &out, Clock::Realtime { watchdog: Duration::from_millis(500) }).await;
    let hostile = net.session().await;
    // Join after a second and a half, as an outsider with a Zenoh client would, and learn the
    // run's identity from one of its frames: it is no secret.
    let frames = hostile.declare_subscriber(net.swarm.key(Key::Frame)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let heard: FrameMsg = decode(&frames.recv_async().await.unwrap().payload().to_bytes()).unwrap();
    drop(frames);
    let run = heard.run;
    assert_ne!(run, 0, "a world's run has an identity");
    let put = |key: Key, bytes: Vec<u8>| {
        let (h, k) = (&hostile, net.swarm.key(key));
        async move { h.put(k, bytes).await.unwrap() }
    };
    let real = stmr_world::World::new(&s, s.seed).frame().clone();
    let forged_frame = PoseFrame {
        tick: 1_000_000_000_000,
        stamp: 5e10,
        poses: real.poses.iter().map(|p| stmr_proto::Pose { tick: 1_000_000_000_000, ..*p }).collect(),
    };
    for _ in 0..5 {
        put(Key::Frame, encode(&FrameMsg { run, frame: forged_frame.clone() }).unwrap()).await;
    }
    let forged_cmd = |run, agent, tick, v, omega, with_report: bool| CmdMsg {
        run,
        command: VelocityCommand { agent, tick, v, omega },
        attention: with_report.then(|| AttentionReport { agent, tick, edges: vec![], stmd: None }),
    };
    for id in 0..3 {
        put(Key::Cmd(id), encode(&forged_cmd(run, id, 1_000_000_000, 1e9, -1e9, false)).unwrap()).await;
    }
    // Another run (a stray world, a replay): frames at a plausible tick, commands of the tick
    // the world is at, with reports, and an end of that run. None of it is taken.
    let now = heard.frame.tick + 1;
    let stray = run ^ 0x5a5a;
    for _ in 0..5 {
        let frame = PoseFrame { tick: now, ..real.clone() };
        put(Key::Frame, encode(&FrameMsg { run: stray, frame }).unwrap()).await;
    }
    for id in 0..3 {
        put(Key::Cmd(id), encode(&forged_cmd(stray, id, now, 1e9, -1e9, true)).unwrap()).await;
    }
    let clock = |run, tick, finished| stmr_proto::ClockTick {
        run,
        tick,
        stamp: 0.0,
        dt: s.dt,
        mode: stmr_proto::ClockMode::Realtime,
        ticks: Some(tick),
        finished,
    };
    put(Key::Clock, encode(&clock(stray, now, true)).unwrap()).await;
    // The largest tick there is, on every key, including an end of run: no receiver may
    // overflow on it (a debug build would panic), and none may end early.
    let last = u64::MAX;
    let far = PoseFrame { tick: last, stamp: 0.0, poses: vec![] };
    put(Key::Frame, encode(&FrameMsg { run, frame: far }).unwrap()).await;
    put(Key::Cmd(1), encode(&forged_cmd(run, 1, last, 0.0, 0.0, true)).unwrap()).await;
    put(Key::Cmd(4), encode(&forged_cmd(run, 4, last, 0.0, 0.0, false)).unwrap()).await;
    put(Key::Clock, encode(&clock(run, last, true)).unwrap()).await;
    let (summary, seen) = swarm.finish().await;
    let summary = summary.unwrap_or_else(|e| panic!("the run was degraded: {e}"));
    hostile.close().await.unwrap();
    assert!(summary.healthy, "{:?}", summary.runtime);
    let runtime = summary.runtime.unwrap();
    let latency = runtime.latency.unwrap();
    let agent_ticks = u64::from(s.agents) * (summary.ticks + 1);
    assert!(latency.missed_ticks * 100 <= agent_ticks, "{} of {agent_ticks} missed", latency.missed_ticks);
    for id in 0..s.agents {
        let mine = &runtime.drops[&format!("agent/{id}")];
        assert_eq!(mine.get("frame/implausible-tick").copied(), Some(6), "agent {id}: {:?}", runtime.drops);
        assert_eq!(mine.get("frame/other-run").copied(), Some(5), "agent {id}: {:?}", runtime.drops);
    }
    let world = &runtime.drops["world"];
    assert_eq!(world.get("cmd/implausible-tick").copied(), Some(5), "{world:?}");
    assert_eq!(world.get("cmd/other-run").copied(), Some(3), "{world:?}");
    let monitor = &seen.view.drops["monitor"];
    assert_eq!(monitor.get("frame/implausible-tick").copied(), Some(6), "{monitor:?}");
    assert_eq!(monitor.get("frame/other-run").copied(), Some(5), "{monitor:?}");
    // Only the forged commands that carry a report concern the monitor.
    assert_eq!(monitor.get("cmd/implausible-tick").copied(), Some(1), "{monitor:?}");
    assert_eq!(monitor.get("cmd/other-run").copied(), Some(3), "{monitor:?}");
    assert_eq!(monitor.get("clock/implausible-tick").copied(), Some(1), "{monitor:?}");
    assert_eq!(monitor.get("clock/other-run").copied(), Some(1), "{monitor:?}");
    // The forged end of run ended nothing: the monitor saw every tick to the real end.
    assert_eq!(seen.rows.last().map(|r| r.tick), Some(summary.ticks), "the monitor stopped early");
    // No robot ever moved on a forged command (it would have been saturated to v_max): every
    // agent kept its constant speed at every tick.
    let text = std::fs::read_to_string(out.join("trajectories.csv")).unwrap();
    for line in text.lines().skip(1) {
        let v: f64 = line.split(',').nth(6).unwrap().parse().unwrap();
        assert_eq!(v, s.speed, "{line}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_agent_with_the_same_id_refuses_to_start() {
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &[]);
    let first = start_agent_with(&net, 3, &s).await;
    // The first one's token has to reach the router before the second asks.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let session = net.session().await;
    let options = agent::Options {
        id: 3,
        swarm: net.swarm.clone(),
        scenario: ScenarioSource::Given(Box::new(s.clone())),
        exit_when_done: false,
        whole_frame: false,
    };
    let e = tokio::time::timeout(Duration::from_secs(10), agent::run(&session, options, std::future::pending()))
        .await
        .expect("a second agent 3 started instead of refusing")
        .unwrap_err();
    assert!(matches!(e, agent::RunError::DuplicateId { id: 3, .. }), "{e}");
    assert!(e.to_string().contains("agent 3 is already running in swarm default"), "{e}");
    session.close().await.unwrap();
    assert_eq!(first.stop().await, agent::Ended::Shutdown);
    // Once it has gone, the id is free again.
    let again = start_agent_with(&net, 3, &s).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(!again.task.is_finished(), "the id was free again");
    assert_eq!(again.stop().await, agent::Ended::Shutdown);
}

// A real-time run: its ticks must not wait for another test's swarm (the guard serialises whole
// tests, each on a runtime of its own).
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_monitor_that_joins_late_says_since_when_it_counts() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &["duration=4"]);
    let world = start_world_waiting(
        &net,
        &s,
        &tmp.path().join("run"),
        Clock::Realtime { watchdog: Duration::from_secs(1) },
        false,
    )
    .await;
    let mut agents = Vec::new();
    for id in 0..s.agents {
        agents.push(start_agent(&net, id).await);
    }
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let seen = start_monitor(&net).await.join().await;
    let summary = world.join().await.unwrap();
    for a in agents {
        a.stop().await;
    }
    let since = seen.view.since_tick.expect("the monitor saw frames");
    assert!(since > 10, "joined at tick {since}");
    assert_eq!(seen.rows.first().map(|r| r.tick), Some(since));
    assert_eq!(seen.view.json()["since_tick"].as_u64(), Some(since));
    let line = seen.view.line().unwrap();
    assert!(line.contains(&format!("since tick {since}: joined late")), "{line}");
    assert_eq!(seen.rows.last().map(|r| r.tick), Some(summary.ticks));
}

// The guard serialises whole tests, each on a runtime of its own: no task of this runtime
// ever waits for it.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn absurd_commands_inside_the_run_are_refused_and_the_run_stays_the_simulators() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &["duration=4", "seed=3"]);
    let out = tmp.path().join("run");
    let swarm = LocalSwarm::start(&net, &s, &out, Clock::Lockstep { deadline: Duration::from_secs(20) }).await;
    // A forger who listens first: every frame it hears, it answers for agents 0–2 with the
    // current tick, the run's id and a command no agent could send.
    let (hostile, forged) = forge_commands(&net, 0, s.ticks(), 1e9, -1e9).await;
    let (summary, _) = swarm.finish().await;
    let summary = summary.unwrap();
    hostile.close().await.unwrap();
    assert!(forged > 30, "the forger heard only {forged} frames");
    assert_same_run(&out, &simulate(&s, &tmp.path().join("sim")));
    let world = &summary.runtime.unwrap().drops["world"];
    let refused = world.get("cmd/out-of-limits").copied().unwrap_or(0);
    // Every forged command is refused as out of limits, whenever it came, except the last
    // frame's three, which may come after the world's end: never taken, never counted twice.
    assert!((forged - 3..=forged).contains(&refused), "{refused} of {forged}: {world:?}");
    assert_eq!(world.get("cmd/stale"), None, "{world:?}");
}
