//! Memory is bounded by the run's configuration, never by its input. Two equal bursts of
//! well-formed forged traffic go into a running real-time swarm: frames of 4,000 poses at
//! implausible ticks and of another run, commands with attention reports for every id and for
//! far-away ticks and other runs, ends of run of other ticks. The world, the monitor, the agents
//! and their router run in this test's process (its own test binary, so no other test shares
//! it). The first burst may raise its resident memory to the allocator's high-water mark; the
//! second, as large, must not raise it again (state that grew with forged ids or ticks would),
//! and the run stays healthy with every forgery counted where it arrived.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::time::Duration;

use stmr_proto::keys::{Key, Swarm};
use stmr_proto::{
    AttentionEdge, AttentionReport, ClockMode, ClockTick, CmdMsg, FrameMsg, Pose, PoseFrame, VelocityCommand, decode,
    encode,
};
use stmr_world::runtime::Clock;
use zenoh::qos::CongestionControl;

mod common;
use common::{LocalSwarm, Net, scenario};

/// Resident memory of `pid` (KiB), from `/proc/<pid>/status`.
fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// One burst of forged traffic in the run `run`, around tick `tick`; returns the bytes sent.
async fn burst(session: &zenoh::Session, swarm: &Swarm, run: u64, tick: u64, agents: u32) -> usize {
    let mut sent = 0;
    let pose = |agent: u32, tick: u64| Pose { agent, tick, stamp: 1.0, x: 0.5, y: 0.5, theta: 0.1, v: 0.1, omega: 0.0 };
    for i in 0..10u64 {
        // Far ahead in this run, or at a plausible tick of another run, and far larger than any
        // frame of the run: never decoded, never sized into anything (a dense graph of 4,000
        // nodes would take 128 MiB).
        let (r, t) = if i % 2 == 0 { (run, 1_000_000_000_000 + i) } else { (run ^ 0xdead, tick + i) };
        let frame = PoseFrame { tick: t, stamp: 1.0, poses: (0..4_000).map(|a| pose(a, t)).collect() };
        let bytes = encode(&FrameMsg { run: r, frame }).unwrap();
        sent += bytes.len();
        // Blocking, as a determined sender would: a message larger than Zenoh's queue is
        // otherwise dropped by the sender's own session.
        session.put(swarm.key(Key::Frame), bytes).congestion_control(CongestionControl::Block).await.unwrap();
        // And one of the run's own size, which is decoded and then judged by its tick and run.
        // Blocking too: right behind the large one, Zenoh's default (drop when the queue is
        // full) sometimes lost it at the sender, and every receiver then counted one fewer.
        let frame = PoseFrame { tick: t, stamp: 1.0, poses: (0..agents).map(|a| pose(a, t)).collect() };
        let bytes = encode(&FrameMsg { run: r, frame }).unwrap();
        session.put(swarm.key(Key::Frame), bytes).congestion_control(CongestionControl::Block).await.unwrap();
        tokio::time::sleep(Duration::from_millis(200)).await;
        // Commands with reports for every id of the run and beyond, for ticks far ahead, far
        // behind, and of another run.
        for k in 0..200u64 {
            let agent = u32::try_from(k % u64::from(agents + 3)).unwrap();
            let t = match k % 3 {
                0 => 1_000_000 + k * 7919 + i,
                1 => k % 10,
                _ => tick + 1,
            };
            let run = if k % 3 == 2 { run ^ 0xbeef } else { run };
            let edges = (0..agents)
                .filter(|&n| n != agent)
                .map(|n| AttentionEdge { neighbour: n, weight: 1.0, feedback: 1.0 })
                .collect();
            let msg = CmdMsg {
                run,
                command: VelocityCommand { agent, tick: t, v: 1e3, omega: -1e3 },
                attention: Some(AttentionReport { agent, tick: t, edges, stmd: None }),
            };
            let bytes = encode(&msg).unwrap();
            sent += bytes.len();
            session.put(swarm.key(Key::Cmd(agent)), bytes).await.unwrap();
        }
        let end = ClockTick {
            run,
            tick: 5_000_000 + i,
            stamp: 0.0,
            dt: 0.05,
            mode: ClockMode::Realtime,
            ticks: Some(u64::MAX),
            finished: true,
        };
        session.put(swarm.key(Key::Clock), encode(&end).unwrap()).await.unwrap();
    }
    sent
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hostile_burst_leaves_memory_where_it_was() {
    let tmp = tempfile::tempdir().unwrap();
    let net = Net::new().await;
    let s = scenario("turtlebot-5", &["duration=12"]);
    let out = tmp.path().join("run");
    let swarm = LocalSwarm::start(&net, &s, &out, Clock::Realtime { watchdog: Duration::from_millis(500) }).await;
    let hostile = net.session().await;
    // The run's identity and tick, from one of its frames (an outsider can do as much).
    let frames = hostile.declare_subscriber(net.swarm.key(Key::Frame)).await.unwrap();
    let heard = tokio::time::timeout(Duration::from_secs(60), frames.recv_async()).await.expect("no frame").unwrap();
    let heard: FrameMsg = decode(&heard.payload().to_bytes()).unwrap();
    drop(frames);
    tokio::time::sleep(Duration::from_millis(1500)).await;

    let me = std::process::id();
    let before = rss_kib(me);
    let first = burst(&hostile, &net.swarm, heard.run, heard.frame.tick + 30, s.agents).await;
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let middle = rss_kib(me);
    let second = burst(&hostile, &net.swarm, heard.run, heard.frame.tick + 100, s.agents).await;
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let after = rss_kib(me);
    let (summary, seen) = swarm.finish().await;
    hostile.close().await.unwrap();
    let summary = summary.unwrap_or_else(|e| panic!("the run was degraded: {e}"));

    assert!(first > 2_000_000 && second == first, "{first} and {second} bytes sent");
    let figures = format!("resident memory {before} → {middle} → {after} KiB for 2 × {first} bytes of forgeries");
    // The first burst may take the allocator to its high-water mark, within bounds…
    assert!(middle <= before + 32 * 1024, "{figures}");
    // …and an equal second burst adds nothing that lasts.
    assert!(after <= middle + 4 * 1024, "{figures}");

    // Everything was rejected where it arrived, and counted.
    assert!(summary.healthy, "{:?}", summary.runtime);
    let drops = summary.runtime.unwrap().drops;
    let count = |process: &str, reason: &str| drops.get(process).and_then(|c| c.get(reason)).copied().unwrap_or(0);
    for id in 0..s.agents {
        let me = format!("agent/{id}");
        assert_eq!(count(&me, "frame/too-large"), 20, "{drops:?}");
        assert_eq!(count(&me, "frame/implausible-tick"), 10, "{drops:?}");
        assert_eq!(count(&me, "frame/other-run"), 10, "{drops:?}");
    }
    for reason in ["cmd/implausible-tick", "cmd/other-run", "cmd/unknown-agent", "cmd/stale"] {
        assert!(count("world", reason) > 0, "world: no {reason}: {drops:?}");
    }
    let monitor = &seen.view.drops["monitor"];
    assert_eq!(monitor.get("frame/too-large").copied(), Some(20), "{monitor:?}");
    assert_eq!(monitor.get("frame/implausible-tick").copied(), Some(10), "{monitor:?}");
    assert_eq!(monitor.get("frame/other-run").copied(), Some(10), "{monitor:?}");
    for reason in ["cmd/implausible-tick", "cmd/other-run", "cmd/unknown-agent", "clock/implausible-tick"] {
        assert!(monitor.get(reason).is_some_and(|&n| n > 0), "monitor: no {reason}: {monitor:?}");
    }
    println!("{figures}");
}
