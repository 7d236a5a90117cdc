//! A swarm over several hosts, for real: four Linux network namespaces, host 0 joined to each of
//! hosts 1–3 by its own veth link. Every host runs its own `stmr router`, the routers of hosts 1–3
//! linked to host 0's; host 0 runs the world and the monitor, hosts 1–3 a third of the agents each,
//! every process a client of its own host's router (docs/hosts.md). Needs root and `ip netns`
//! (skipped with a line saying so otherwise, failed instead with `STMR_NETNS=require`).
//!
//! What must hold, for the whole frame and for near frames (one host's agents taking the whole
//! frame): the run is byte-identical to `stmr sim`, the monitor on host 0 sees every tick as
//! recorded, and the bytes host 0 sends down each link per tick are what the scheme says — one
//! whole frame for all of a host's agents, or the sum of its agents' own neighbourhoods, computed
//! here from the recorded poses.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use stmr_proto::{FrameMsg, Neighbourhoods, PoseFrame, encode};
use stmr_tests::netns::{Link, Netns, or_skip};
use stmr_tests::{Reaped, assert_same_run, free_port, serial, sim, summary};

const AGENT_HOSTS: u32 = 3;
const AGENTS: u32 = 60;
const RANGE: f64 = 1.0;
const SECONDS: &str = "8";
const SEED: &str = "4";

/// paper-sim-20's density (20 agents in a 3 m square) at 60 agents.
fn overrides(frames: &str) -> Vec<String> {
    let side = 3.0 * (f64::from(AGENTS) / 20.0).sqrt();
    vec![
        format!("agents={AGENTS}"),
        format!("initial.side={side}"),
        format!("sensing.range={RANGE}"),
        format!("sensing.frames={frames}"),
        format!("duration={SECONDS}"),
    ]
}

fn set_args(sets: &[String]) -> Vec<&str> {
    sets.iter().flat_map(|s| ["--set", s.as_str()]).collect()
}

/// The host an agent runs on: agents are dealt out in turn.
fn host_of(agent: u32) -> u32 {
    agent % AGENT_HOSTS
}

/// Every tick's poses, from a run's log.
fn frames(dir: &Path) -> Vec<PoseFrame> {
    let log = stmr_rundir::runlog::read_log(std::fs::File::open(dir.join("run.log")).unwrap()).unwrap();
    assert!(log.error.is_none(), "{:?}", log.error);
    log.frames().into_iter().cloned().collect()
}

/// Encoded size of a frame message (sizes depend on ids and ticks, not on the numbers).
fn size(frame: PoseFrame) -> u64 {
    encode(&FrameMsg { run: u64::MAX, frame }).unwrap().len() as u64
}

/// The payload bytes per tick the world sends towards each agent host: its agents' near frames
/// (`near`), or one whole frame (`whole`), over every tick of the run (sizes depend on ids and
/// ticks, not on the numbers).
fn expected_per_tick(frames: &[PoseFrame], near_hosts: &[u32]) -> BTreeMap<u32, f64> {
    let mut sum: BTreeMap<u32, u64> = BTreeMap::new();
    for f in frames {
        let n = Neighbourhoods::new(f, RANGE);
        for host in 0..AGENT_HOSTS {
            let bytes = if near_hosts.contains(&host) {
                f.poses.iter().filter(|p| host_of(p.agent) == host).map(|p| size(n.frame_of(f, p.agent))).sum()
            } else {
                size(f.clone())
            };
            *sum.entry(host).or_default() += bytes;
        }
    }
    sum.into_iter().map(|(h, b)| (h, b as f64 / frames.len() as f64)).collect()
}

struct Measured {
    /// Bytes host 0 sent down each agent host's link per tick, and received from it.
    down: BTreeMap<u32, f64>,
    up: BTreeMap<u32, f64>,
}

/// One run over the four hosts; agents on `whole_hosts` take the whole frame.
fn run(dir: &Path, frames: &str, whole_hosts: &[u32]) -> Measured {
    std::fs::create_dir_all(dir).unwrap();
    let port = free_port().to_string();
    let world_host = Netns::new("host0");
    let hosts: Vec<Netns> = (1..=AGENT_HOSTS).map(|h| Netns::new(&format!("host{h}"))).collect();
    let links: Vec<Link> = hosts.iter().enumerate().map(|(i, h)| Link::new(&world_host, h, 40 + i as u8)).collect();
    let local = format!("tcp/127.0.0.1:{port}");
    let log = |name: &str| dir.join(format!("{name}.log"));
    let mut procs: Vec<Reaped> = Vec::new();
    // The hub's link limit would count each host's router as one client (all its agents' commands
    // in one burst); each host's own router limits its own clients.
    let hub = ["router", "--listen", &format!("tcp/0.0.0.0:{port}"), "--link-limit", "0"];
    procs.push(world_host.spawn("stmr", &hub, Some(&log("router0"))));
    for (h, (ns, link)) in hosts.iter().zip(&links).enumerate() {
        let up = format!("tcp/{}:{port}", link.addr_a);
        procs.push(ns.spawn(
            "stmr",
            &["router", "--listen", &local, "--connect", &up],
            Some(&log(&format!("router{}", h + 1))),
        ));
    }
    let before: Vec<(u64, u64)> = links.iter().map(Link::bytes_a).collect();
    let sets = overrides(frames);
    let out = dir.join("run");
    let mut world_args = vec!["paper-sim-20", "--seed", SEED, "--connect", &local, "--out", out.to_str().unwrap()];
    world_args.extend(set_args(&sets));
    // Identity needs every agent to answer every tick, however slowly a loaded machine runs.
    world_args.extend(["--deadline-ms", "20000", "--wait-monitor", "--start-timeout", "120"]);
    let mut world = world_host.spawn("stmr-world", &world_args, Some(&log("world")));
    let live = dir.join("live-metrics.csv");
    let mut monitor = world_host.spawn(
        "stmr-monitor",
        &["--connect", &local, "--exit-when-done", "--out", live.to_str().unwrap()],
        Some(&log("monitor")),
    );
    for id in 0..AGENTS {
        let host = host_of(id);
        let id_s = id.to_string();
        let mut args = vec!["--id", id_s.as_str(), "--connect", &local, "--exit-when-done"];
        if whole_hosts.contains(&host) {
            args.push("--whole-frame");
        }
        procs.push(hosts[host as usize].spawn("stmr-agent", &args, Some(&log(&format!("agent-{id}")))));
    }
    let status = world.wait_for(Duration::from_secs(300));
    let world_log = std::fs::read_to_string(log("world")).unwrap_or_default();
    assert!(status.is_some_and(|s| s.success()), "the world failed ({status:?}):\n{world_log}");
    let after: Vec<(u64, u64)> = links.iter().map(Link::bytes_a).collect();
    assert!(monitor.wait_for(Duration::from_secs(30)).is_some_and(|s| s.success()), "the monitor failed");
    let s = summary(&out);
    assert_eq!(s["healthy"], true, "{}", s["runtime"]);
    let events = s["runtime"]["events"].as_array().unwrap();
    assert!(events.iter().all(|e| e["kind"] == "joined"), "{events:?}");
    let ticks = s["ticks"].as_u64().unwrap() as f64 + 1.0;
    let per_tick = |i: usize, f: fn(&(u64, u64)) -> u64| (f(&after[i]) - f(&before[i])) as f64 / ticks;
    Measured {
        down: (0..AGENT_HOSTS).map(|h| (h, per_tick(h as usize, |b| b.0))).collect(),
        up: (0..AGENT_HOSTS).map(|h| (h, per_tick(h as usize, |b| b.1))).collect(),
    }
}

#[test]
fn a_swarm_over_four_hosts_decides_as_one_process_and_each_link_carries_its_hosts_share() {
    if !or_skip("a_swarm_over_four_hosts_decides_as_one_process_and_each_link_carries_its_hosts_share") {
        return;
    }
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("sim");
    let sets = overrides("near");
    sim(&[&["paper-sim-20", "--seed", SEED][..], &set_args(&sets)].concat(), &reference);
    let poses = frames(&reference);

    // Whole frames everywhere; then near frames, host 2's agents taking the whole frame anyway.
    let cases: [(&str, &str, &[u32]); 2] = [("full", "full", &[]), ("near", "near", &[2])];
    let mut table = String::from("host  agents  scheme  payload B/tick  sent B/tick  received B/tick\n");
    for (name, frames_mode, whole_hosts) in cases {
        let dir = tmp.path().join(name);
        let m = run(&dir, frames_mode, whole_hosts);
        assert_same_run(&dir.join("run"), &reference);
        assert_eq!(
            std::fs::read(dir.join("live-metrics.csv")).unwrap(),
            std::fs::read(reference.join("metrics.csv")).unwrap(),
            "{name}: the monitor on host 0 saw what was recorded"
        );
        let near_hosts: Vec<u32> = if frames_mode == "near" {
            (0..AGENT_HOSTS).filter(|h| !whole_hosts.contains(h)).collect()
        } else {
            vec![]
        };
        let expected = expected_per_tick(&poses, &near_hosts);
        for host in 0..AGENT_HOSTS {
            let (payload, sent, received) = (expected[&host], m.down[&host], m.up[&host]);
            let scheme = if near_hosts.contains(&host) { "near" } else { "whole" };
            table.push_str(&format!(
                "{:>4}  {:>6}  {scheme:>6}  {payload:>14.0}  {sent:>11.0}  {received:>15.0}\n",
                host + 1,
                AGENTS / AGENT_HOSTS
            ));
            // The frames' own bytes cross the link, and little more: Zenoh's and TCP/IP's headers,
            // the clock, the declarations and the scenario at the start. A scheme that sent more
            // (every agent its own whole frame: 20× the whole frame) or less (near frames
            // where whole ones were due) is out of these bounds.
            assert!(
                sent >= payload && sent <= payload * 1.3 + 1500.0,
                "{name}, host {}: {sent:.0} B/tick sent down its link, for {payload:.0} B/tick of frames\n{table}",
                host + 1
            );
        }
    }
    eprintln!("bytes per tick on each agent host's link (from host 0):\n{table}");
}
