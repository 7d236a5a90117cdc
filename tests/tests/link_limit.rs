//! A router's per-link limit (`--link-limit`, Zenoh's ingress downsampling on `frame` and
//! `cmd/*`): a client putting as fast as it can gets at most the limit's rate through on each of
//! those keys, and everything through on any other key; 0 switches it off; a configuration
//! file's own `downsampling` wins. Real routers and clients on loopback.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use stmr_net::{Mode, ZenohArgs};
use stmr_tests::free_port;
use zenoh::qos::CongestionControl;

const SENT: u64 = 2_000;

/// Put `SENT` messages as fast as possible on each key through a router limited to `hz` per
/// link; how many arrived per key, and how long the sending took.
async fn through(router: ZenohArgs, keys: &[&str]) -> (Vec<u64>, Duration) {
    let endpoint = router.listen[0].clone();
    let _router = router.open(Mode::Router).await.unwrap();
    let client = || ZenohArgs::client(&endpoint, "default").config(Mode::Client).unwrap();
    let reader = zenoh::open(client()).await.unwrap();
    let mut counts = Vec::new();
    let mut subs = Vec::new();
    for key in keys {
        let n = Arc::new(AtomicU64::new(0));
        let c = n.clone();
        subs.push(
            reader.declare_subscriber(*key).callback(move |_| _ = c.fetch_add(1, Ordering::Relaxed)).await.unwrap(),
        );
        counts.push(n);
    }
    let writer = zenoh::open(client()).await.unwrap();
    // The subscriptions reach the writer's router first.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let started = Instant::now();
    for _ in 0..SENT {
        for key in keys {
            // Blocking, not Zenoh's default of dropping when the queue is full: only the router
            // drops here.
            writer.put(*key, vec![1u8; 16]).congestion_control(CongestionControl::Block).await.unwrap();
        }
    }
    let took = started.elapsed();
    // Reliable and in order: once a last message on a key outside the rules arrives, all has.
    let done = Arc::new(AtomicU64::new(0));
    let d = done.clone();
    let _end =
        reader.declare_subscriber("stmr/end").callback(move |_| _ = d.fetch_add(1, Ordering::Relaxed)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    writer.put("stmr/end", vec![0u8]).congestion_control(CongestionControl::Block).await.unwrap();
    let until = Instant::now() + Duration::from_secs(20);
    while done.load(Ordering::Relaxed) == 0 && Instant::now() < until {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(done.load(Ordering::Relaxed), 1, "the end marker never arrived");
    (counts.iter().map(|n| n.load(Ordering::Relaxed)).collect(), took)
}

fn router(hz: f64, config: Option<std::path::PathBuf>) -> ZenohArgs {
    ZenohArgs {
        listen: vec![format!("tcp/127.0.0.1:{}", free_port())],
        connect: Vec::new(),
        mode: Some(Mode::Router),
        config,
        link_limit: hz,
        ..ZenohArgs::client("tcp/127.0.0.1:1", "default")
    }
}

const KEYS: [&str; 4] = ["stmr/default/frame", "stmr/default/cmd/0", "stmr/other/cmd/7", "stmr/default/clock"];

/// At most one message per 1/hz of sending, plus the first.
fn most(hz: f64, took: Duration) -> u64 {
    (took.as_secs_f64() * hz).ceil() as u64 + 1
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flooding_link_gets_the_limit_through_on_frames_and_commands_and_everything_elsewhere() {
    let hz = 200.0;
    let (got, took) = through(router(hz, None), &KEYS).await;
    // One rule for frames, one for every command key (one link carries one agent's commands).
    let (frames, cmds) = (got[0], got[1] + got[2]);
    assert!(frames >= 1 && frames <= most(hz, took), "frames: {frames} of {SENT} in {took:?} at {hz} Hz");
    assert!(cmds >= 1 && cmds <= most(hz, took), "commands: {cmds} of {} in {took:?} at {hz} Hz", 2 * SENT);
    assert_eq!(got[3], SENT, "a key outside the rules is not limited");
    // The limit dropped most: sending 4 × 2,000 puts takes far less than 10 s.
    assert!(got[0] < SENT / 2, "{got:?} in {took:?}");
    eprintln!("{hz} Hz: {got:?} of {SENT} each in {took:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_limit_when_switched_off() {
    let (got, _) = through(router(0.0, None), &KEYS).await;
    assert_eq!(got, vec![SENT; 4]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_configuration_files_own_downsampling_wins() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("router.json5");
    // Its own rule limits only the clock; frames and commands pass.
    std::fs::write(
        &file,
        r#"{ downsampling: [{ flows: ["ingress"], messages: ["put"], rules: [{ key_expr: "stmr/*/clock", freq: 200.0 }] }] }"#,
    )
    .unwrap();
    let (got, took) = through(router(200.0, Some(file)), &KEYS).await;
    assert_eq!(&got[..3], &[SENT; 3], "{got:?}");
    assert!(got[3] <= most(200.0, took), "{got:?} in {took:?}");
}

#[test]
fn a_rate_that_is_not_a_number_is_refused() {
    let err = router(f64::NAN, None).config(Mode::Router).unwrap_err();
    assert!(err.to_string().contains("--link-limit"), "{err}");
}

/// A client floods a running `stmr up` (the world hosts the router, default limits) with garbage
/// on `cmd/0` and on `frame` as fast as its link takes it: the lockstep run stays byte-identical to
/// `stmr sim`, no agent is disturbed, and the world and each agent count at most the limits' worth
/// of what got through (20,000 commands a second, 100 frames: the world's own cross no link).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_frames_and_commands_gets_no_more_than_the_limit_through_and_changes_nothing() {
    use stmr_proto::keys::{Key, Swarm};
    use stmr_tests::{Reaped, assert_same_run, sim, summary};

    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let (out, log) = (tmp.path().join("run"), tmp.path().join("up.log"));
    let args = ["up", "default", "--seconds", "8", "--seed", "3", "--port", &port.to_string()];
    let mut up = Reaped::spawn("stmr", &[&args[..], &["--out", out.to_str().unwrap()]].concat(), Some(&log));
    let session =
        zenoh::open(ZenohArgs::client(&format!("tcp/127.0.0.1:{port}"), "default").config(Mode::Client).unwrap())
            .await
            .unwrap();
    let swarm = Swarm::default();
    let (cmd, frame) = (swarm.key(Key::Cmd(0)), swarm.key(Key::Frame));
    // Starts with the protocol's version byte, then cannot decode.
    let garbage = [vec![stmr_proto::codec::PROTOCOL_VERSION], vec![0xFF; 60]].concat();
    let mut sent = 0u64;
    while up.0.try_wait().unwrap().is_none() {
        for _ in 0..200 {
            session.put(&cmd, garbage.clone()).await.unwrap();
            session.put(&frame, garbage.clone()).await.unwrap();
            sent += 2;
        }
        tokio::task::yield_now().await;
    }
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        up.wait_for(Duration::from_secs(60)).is_some_and(|s| s.success()),
        "stmr up failed under the flood:\n{text}"
    );
    session.close().await.unwrap();

    let s = summary(&out);
    let events: Vec<_> = s["runtime"]["events"].as_array().unwrap().iter().filter(|e| e["kind"] != "joined").collect();
    assert!(events.is_empty(), "agents were disturbed: {events:?}");
    let local = tmp.path().join("sim");
    sim(&["default", "--set", "duration=8", "--seed", "3"], &local);
    assert_same_run(&out, &local);
    // The flood ran from before the first tick to the end: at most the limit's rate for as long.
    let wall = s["wall_seconds"].as_f64().unwrap() + 10.0;
    let most = (wall * stmr_net::LINK_LIMIT_HZ) as u64;
    let drops = &s["runtime"]["drops"];
    let world: u64 = drops["world"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| k.starts_with("cmd/"))
        .map(|(_, n)| n.as_u64().unwrap())
        .sum();
    assert!(world > 0 && world <= most, "the world counted {world} bad commands of {sent} sent: {drops}");
    let agent0: u64 = drops["agent/0"]
        .as_object()
        .unwrap_or_else(|| panic!("{drops}"))
        .iter()
        .filter(|(k, _)| k.starts_with("frame/"))
        .map(|(_, n)| n.as_u64().unwrap())
        .sum();
    // The world hosts the router: a frame from any link is a stranger's, let through at 100 a second.
    let most_frames = (wall * stmr_net::WORLD_ROUTER_FRAME_HZ) as u64;
    assert!(agent0 > 0 && agent0 <= most_frames, "agent 0 counted {agent0} bad frames of {} sent: {drops}", sent / 2);
    assert!(sent / 2 > 4 * most.min(world.max(agent0)), "the flood was too slow to test a limit: {sent} sent, {drops}");
}

/// A lockstep command lost on the way (here to a limit far below the tick rate: 50 Hz, while
/// ticks come every few milliseconds) is asked for again: the world sends the tick's frame again,
/// each agent that already decided answers with the same command, and the run stays
/// byte-identical to `stmr sim`, slower, with every agent kept.
#[test]
fn a_lost_lockstep_command_is_asked_for_again_and_the_run_stays_identical() {
    use stmr_tests::{Reaped, assert_same_run, sim, summary};

    let tmp = tempfile::tempdir().unwrap();
    let (out, log) = (tmp.path().join("run"), tmp.path().join("up.log"));
    let port = free_port().to_string();
    let args = ["up", "default", "--seconds", "1.5", "--seed", "4", "--port", &port, "--link-limit", "50"];
    let mut up = Reaped::spawn("stmr", &[&args[..], &["--out", out.to_str().unwrap()]].concat(), Some(&log));
    let status = up.wait_for(Duration::from_secs(240));
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.is_some_and(|s| s.success()), "stmr up failed:\n{text}");
    let s = summary(&out);
    let events: Vec<_> = s["runtime"]["events"].as_array().unwrap().iter().filter(|e| e["kind"] != "joined").collect();
    assert!(events.is_empty(), "agents were lost: {events:?}");
    let resent = s["runtime"]["drops"]["world"]["frame/resent"].as_u64().unwrap_or(0);
    assert!(resent > 0, "no command was lost, so this tests nothing: {}", s["runtime"]["drops"]);
    let local = tmp.path().join("sim");
    sim(&["default", "--set", "duration=1.5", "--seed", "4"], &local);
    assert_same_run(&out, &local);
}
