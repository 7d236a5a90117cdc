//! Forgeries inside the run, by an outside client that listens first: it hears a real frame, so it
//! has the run id and the current tick. Plausible forgeries cannot be told from the real thing on
//! an open router, but two different messages for one slot can: they are counted, they raise an
//! event, and they fail the run's health. Whatever was forged, the swarm is back at once when the
//! forger stops. Each test has its own loopback port, multicast scouting off.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::collections::BTreeSet;
use std::time::Duration;

use stmr_proto::keys::Key;
use stmr_proto::{FrameMsg, PoseFrame, decode, encode};
use stmr_tests::serial;
use stmr_world::runtime::Clock;

mod common;
use common::*;

/// Frame `heard` one tick on, every neighbour moved 50 m (even ids east, odd ids west).
fn next_frame_moved(heard: &FrameMsg, dt: f64) -> FrameMsg {
    let mut frame: PoseFrame = heard.frame.clone();
    frame.tick += 1;
    frame.stamp += dt;
    for p in &mut frame.poses {
        p.x += if p.agent % 2 == 0 { 50.0 } else { -50.0 };
    }
    FrameMsg { run: heard.run, frame }
}

/// Every process's count of `key` in the run's summary.
fn counts(summary: &serde_json::Value, key: &str) -> Vec<(String, u64)> {
    summary["runtime"]["drops"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(p, c)| (p.clone(), c.get(key).and_then(serde_json::Value::as_u64).unwrap_or(0)))
        .collect()
}

/// The fourth forgery: right after each of 20 real frames k, a forged frame k + 1 of the
/// run with every neighbour moved 50 m. Run in lockstep and in real time.
async fn forge_next_frames(clock: Clock, s: &stmr_config::Scenario, first: u64) -> (serde_json::Value, String) {
    forge_next_frames_on(Key::Frame, clock, s, first).await
}

/// [`forge_next_frames`] on `key`: the whole frame, or one agent's near frame.
async fn forge_next_frames_on(
    key: Key,
    clock: Clock,
    s: &stmr_config::Scenario,
    first: u64,
) -> (serde_json::Value, String) {
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let out = tmp.path().join("run");
    let swarm = LocalSwarm::start(&net, s, &out, clock).await;
    let hostile = net.session().await;
    let frames = hostile.declare_subscriber(net.swarm.key(key)).await.unwrap();
    let (mut forged, mut answered) = (BTreeSet::new(), BTreeSet::new());
    while let Ok(Ok(sample)) = tokio::time::timeout(Duration::from_secs(5), frames.recv_async()).await {
        let bytes = sample.payload().to_bytes().to_vec();
        let Ok(heard) = decode::<FrameMsg>(&bytes) else { continue };
        // Its own, or a real frame sent again (the world asking for a command): not forged upon.
        if forged.contains(&bytes) || heard.frame.tick < first || !answered.insert(heard.frame.tick) {
            continue;
        }
        if forged.len() == 20 || heard.frame.tick >= s.ticks() {
            break;
        }
        let fake = encode(&next_frame_moved(&heard, s.dt)).unwrap();
        hostile.put(net.swarm.key(key), fake.clone()).await.unwrap();
        forged.insert(fake);
    }
    drop(frames);
    let (result, _) = swarm.finish().await;
    hostile.close().await.unwrap();
    assert_eq!(forged.len(), 20, "the forger heard too few frames");
    let error = result.expect_err("a run with forged frames cannot end healthy");
    (stmr_tests::summary(&out), error)
}

fn assert_detected_and_recovered(summary: &serde_json::Value, error: &str, ticks: u64, agents: u32, stop_within: u64) {
    assert!(error.contains("20 frame(s) of this run that the world did not publish"), "{error}");
    assert!(error.contains("possible forgery"), "{error}");
    assert_eq!(summary["healthy"], false, "{summary}");
    assert_eq!(summary["ticks"], ticks, "the run went to its end: {summary}");
    // The world, every agent and the monitor heard each forged frame beside the real one.
    let conflicts = counts(summary, "frame/conflict");
    for (process, n) in &conflicts {
        assert_eq!(*n, 20, "{process}: {conflicts:?}");
    }
    assert_eq!(conflicts.iter().filter(|(p, _)| p.starts_with("agent/")).count(), agents as usize, "{conflicts:?}");
    let events = summary["runtime"]["events"].as_array().unwrap();
    let forged: Vec<_> = events.iter().filter(|e| e["kind"] == "forged-frame").collect();
    assert_eq!(forged.len(), 1, "one event for the forged frames: {events:?}");
    // Back at once: no agent lost or stopped by the watchdog after the forger's last frame.
    let last_forged = forged[0]["tick"].as_u64().unwrap() + 20;
    let bad: Vec<_> = events
        .iter()
        .filter(|e| ["lost", "watchdog"].contains(&e["kind"].as_str().unwrap()))
        .filter(|e| e["tick"].as_u64().unwrap() > last_forged + stop_within)
        .collect();
    assert!(bad.is_empty(), "{bad:?}");
    let problems: Vec<&str> =
        summary["runtime"]["problems"].as_array().unwrap().iter().map(|p| p.as_str().unwrap()).collect();
    assert!(!problems.iter().any(|p| p.contains("never back")), "{problems:?}");
}

// The guard serialises whole tests, each on a runtime of its own: no task of this runtime
// ever waits for it.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_next_frames_are_detected_and_a_lockstep_swarm_never_waits_for_them() {
    let _serial = serial();
    let s = scenario("default", &["duration=10", "seed=1"]);
    let (summary, error) = forge_next_frames(Clock::Lockstep { deadline: Duration::from_secs(2) }, &s, 40).await;
    assert_detected_and_recovered(&summary, &error, s.ticks(), s.agents, 0);
    // In lockstep no tick was missed at all: each agent answered the real frame too.
    let lost = summary["runtime"]["events"].as_array().unwrap().iter().filter(|e| e["kind"] == "lost").count();
    assert_eq!(lost, 0, "{summary}");
}

#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_next_frames_are_detected_and_a_real_time_swarm_is_back_within_a_second() {
    let _serial = serial();
    let s = scenario("default", &["duration=6", "seed=1"]);
    let (summary, error) = forge_next_frames(Clock::Realtime { watchdog: Duration::from_millis(500) }, &s, 30).await;
    assert_detected_and_recovered(&summary, &error, s.ticks(), s.agents, 20);
}

/// With near frames: a forged near frame k + 1 for agent 0 after each of its 20 real ones. The
/// world tells it from its own (it hears near frames from other processes only), agent 0 counts
/// each beside the real one, and nobody else hears them.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_near_frames_are_detected_by_the_world_and_the_agent_they_were_for() {
    let _serial = serial();
    let s = scenario("default", &["duration=10", "seed=1", "sensing.range=2"]);
    assert!(s.sensing.near_frames().is_some());
    let (summary, error) =
        forge_next_frames_on(Key::Near(0), Clock::Lockstep { deadline: Duration::from_secs(2) }, &s, 40).await;
    assert!(error.contains("20 frame(s) of this run that the world did not publish"), "{error}");
    assert_eq!(summary["healthy"], false, "{summary}");
    assert_eq!(summary["ticks"], s.ticks(), "the run went to its end: {summary}");
    let conflicts: std::collections::BTreeMap<String, u64> = counts(&summary, "frame/conflict").into_iter().collect();
    assert_eq!((conflicts.get("world"), conflicts.get("agent/0")), (Some(&20), Some(&20)), "{conflicts:?}");
    let others: Vec<_> =
        conflicts.iter().filter(|(p, n)| !["world", "agent/0"].contains(&p.as_str()) && **n > 0).collect();
    assert!(others.is_empty(), "only the world and agent 0 heard them: {others:?}");
    let events = summary["runtime"]["events"].as_array().unwrap();
    assert_eq!(events.iter().filter(|e| e["kind"] == "forged-frame").count(), 1, "{events:?}");
    assert_eq!(events.iter().filter(|e| e["kind"] == "lost").count(), 0, "{events:?}");
}

/// The third forgery: commands of the run for agents 0–2 at the current tick, within the
/// limits. The world takes the first command of a tick; the second is a conflict either way.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plausible_forged_commands_fail_the_run_with_a_reason_that_names_the_conflict() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &["duration=4", "seed=3"]);
    let out = tmp.path().join("run");
    let swarm = LocalSwarm::start(&net, &s, &out, Clock::Lockstep { deadline: Duration::from_secs(20) }).await;
    let (hostile, forged) = forge_commands(&net, 10, s.ticks() - 1, 0.05, 0.5).await;
    let (result, _) = swarm.finish().await;
    hostile.close().await.unwrap();
    assert!(forged >= 3 * (s.ticks() - 10), "the forger heard only {forged} frames");
    let error = result.expect_err("forged commands cannot end healthy");
    assert!(error.contains("conflicting commands for agent 0 at tick 10: possible forgery"), "{error}");
    let summary = stmr_tests::summary(&out);
    assert_eq!(summary["healthy"], false);
    // Every forged command met the real one: one conflict each, the first of the two taken; only
    // those of the last tick but one may come after the world's last tick.
    let world = counts(&summary, "cmd/conflict").into_iter().find(|(p, _)| p == "world").unwrap().1;
    assert!((forged - 3..=forged).contains(&world), "{world} of {forged}: {summary}");
    let events = summary["runtime"]["events"].as_array().unwrap();
    let conflicts: BTreeSet<u64> =
        events.iter().filter(|e| e["kind"] == "conflict").map(|e| e["agent"].as_u64().unwrap()).collect();
    assert_eq!(conflicts, BTreeSet::from([0, 1, 2]), "one event per agent: {events:?}");
}
