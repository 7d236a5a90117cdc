//! Network faults, for real: the five-Turtlebot relay set-up (`stmr router`, `stmr-world relay`,
//! `stmr-world fake-robots`, five `stmr-agent`) with its links cut, throttled, delayed and its
//! router killed.
//!
//! - In Linux network namespaces (root and `ip netns`; skipped with a line saying so otherwise,
//!   failed instead with `STMR_NETNS=require`): the base station (router and relay) in one
//!   namespace, the robots' bridges (the fake robots) in a second and the agents in a third, each
//!   joined to the base station by its own veth link. The agents' link is cut for 3 s; the robots'
//!   link is throttled with a token bucket.
//! - On loopback (always): the agents' traffic through a fault-injecting TCP proxy (100 ms ± 50 ms
//!   each way, then a 1.5 s stall), and an external `stmr router` killed and restarted mid-run.
//!
//! What must hold: the run goes on to its end; a robot whose commands go stale is stopped by the
//! relay's watchdog within its 0.5 s (plus a tick) and is never moved while stale; it resumes when
//! its agent is heard again; every hold and resume is in the run log; every tick of every robot
//! is recorded.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use stmr_tests::netns::{Link, Netns, or_skip};
use stmr_tests::proxy::{FaultProxy, Faults};
use stmr_tests::{Reaped, csv_rows, free_port, serial, summary, wait_until};

const ROBOTS: u32 = 5;
/// The relay's watchdog (the fleet's `watchdog_ms`) and the scenario's tick.
const WATCHDOG: f64 = 0.5;
const DT: f64 = 0.05;
/// Scheduling allowance on a loaded 2-core machine, on top of the watchdog and one tick.
const SLACK: f64 = 0.15;

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs_f64()
}

/// Where a process runs: here, or inside a namespace.
#[derive(Clone, Copy)]
enum Host<'a> {
    Here,
    In(&'a Netns),
}

impl Host<'_> {
    fn spawn(self, name: &str, args: &[&str], log: &Path) -> Reaped {
        match self {
            Self::Here => Reaped::spawn(name, args, Some(log)),
            Self::In(ns) => ns.spawn(name, args, Some(log)),
        }
    }
}

/// How the processes of a site are placed and connected.
struct Plan<'a> {
    router: Host<'a>,
    /// What the router listens on.
    listen: String,
    relay: Host<'a>,
    /// The endpoint the relay connects to.
    relay_connect: String,
    robots: Host<'a>,
    robots_connect: String,
    agents: Host<'a>,
    agents_connect: String,
    seconds: f64,
}

/// The shipped 5-Turtlebot fleet, `seconds` long.
fn fleet_file(dir: &Path, seconds: f64) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/fleets/turtlebot-5.toml"))
        .unwrap()
        .replace(
            "scenario = \"turtlebot-5\"",
            &format!("scenario = \"turtlebot-5\"\nset = [\"duration={seconds:?}\"]"),
        );
    let path = dir.join("fleet.toml");
    std::fs::write(&path, text).unwrap();
    path
}

struct Site {
    router: Option<Reaped>,
    _fake: Reaped,
    relay: Reaped,
    _agents: Vec<Reaped>,
    dir: PathBuf,
}

fn start(dir: &Path, plan: &Plan<'_>) -> Site {
    let router = Some(plan.router.spawn("stmr", &["router", "--listen", &plan.listen], &dir.join("router.log")));
    let fleet = fleet_file(dir, plan.seconds);
    let f = fleet.to_str().unwrap();
    let fake_out = dir.join("fake");
    let fake = plan.robots.spawn(
        "stmr-world",
        &["fake-robots", "--fleet", f, "--connect", &plan.robots_connect, "--out", fake_out.to_str().unwrap()],
        &dir.join("fake.log"),
    );
    let run = dir.join("run");
    let relay = plan.relay.spawn(
        "stmr-world",
        &[
            "relay",
            "--fleet",
            f,
            "--connect",
            &plan.relay_connect,
            "--out",
            run.to_str().unwrap(),
            "--start-timeout",
            "60",
            "--insecure",
        ],
        &dir.join("relay.log"),
    );
    let agents = (0..ROBOTS)
        .map(|i| {
            let id = i.to_string();
            plan.agents.spawn(
                "stmr-agent",
                &["--id", &id, "--connect", &plan.agents_connect, "--swarm", "turtlebot", "--exit-when-done"],
                &dir.join(format!("agent-{i}.log")),
            )
        })
        .collect();
    Site { router, _fake: fake, relay, _agents: agents, dir: dir.to_path_buf() }
}

/// One command a fake robot received: (unix time, v, ω).
type Received = (f64, f64, f64);

impl Site {
    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }
    fn logs(&self) -> String {
        ["relay.log", "router.log", "fake.log", "agent-0.log"]
            .iter()
            .map(|n| format!("--- {n}\n{}", self.log(n)))
            .collect::<Vec<_>>()
            .join("\n")
    }
    fn commands_of(&self, id: u32) -> Vec<Received> {
        csv_rows(&self.dir.join("fake/commands.csv"))
            .iter()
            .filter(|r| r[1] == f64::from(id))
            .map(|r| (r[0], r[2], r[3]))
            .collect()
    }
    /// Wait until every robot is being steered (a non-zero command each).
    fn wait_steered(&self) {
        let steered = wait_until(Duration::from_secs(90), || {
            (0..ROBOTS).all(|id| self.commands_of(id).iter().any(|c| c.1 != 0.0 || c.2 != 0.0))
        });
        assert!(steered, "the robots were never all steered:\n{}", self.logs());
    }
    /// Wait for the relay to end; its exit status.
    fn finish(&mut self) -> std::process::ExitStatus {
        let status = self.relay.wait_for(Duration::from_secs(120));
        let Some(status) = status else { panic!("the relay did not end:\n{}", self.logs()) };
        // The fake robots flush their records every odometry tick: let the last zeros land.
        std::thread::sleep(Duration::from_millis(300));
        status
    }
}

fn moving(c: &Received) -> bool {
    c.1 != 0.0 || c.2 != 0.0
}

/// The relay's hold of robot `id` around a fault from `from` to `to` (unix times): the robot
/// was stopped within the watchdog of its last command, got nothing but zero velocity until the
/// fault was over, and was steered again afterwards. Returns (stop delay, resume delay after `to`).
fn held_and_resumed(site: &Site, id: u32, from: f64, to: f64) -> (f64, f64) {
    let cmds = site.commands_of(id);
    let before: Vec<&Received> = cmds.iter().filter(|c| c.0 < to && moving(c)).collect();
    let last = before.last().unwrap_or_else(|| panic!("robot {id} was never steered before the fault"));
    assert!(last.0 < from + 0.25, "robot {id} got a moving command {:.3} s into the fault", last.0 - from);
    let stop = cmds.iter().find(|c| c.0 > last.0 && !moving(c));
    let stop = stop.unwrap_or_else(|| panic!("robot {id} was never stopped after {:.3}", last.0));
    let delay = stop.0 - last.0;
    assert!(
        delay <= WATCHDOG + DT + SLACK,
        "robot {id}: stopped {delay:.3} s after its last command (watchdog {WATCHDOG} s)"
    );
    let again = cmds.iter().find(|c| c.0 > stop.0 && moving(c));
    let again = again.unwrap_or_else(|| panic!("robot {id} was never steered again after the fault"));
    assert!(again.0 >= to - 0.05, "robot {id} moved {:.3} s before the fault was over", to - again.0);
    (delay, again.0 - to)
}

/// Every tick of every robot is in `trajectories.csv`, and the run log's events are the summary's.
fn record_complete(run: &Path) -> serde_json::Value {
    let sum = summary(run);
    let ticks = sum["ticks"].as_u64().unwrap();
    let traj = csv_rows(&run.join("trajectories.csv"));
    for id in 0..ROBOTS {
        let mine: Vec<u64> = traj.iter().filter(|t| t[2] == f64::from(id)).map(|t| t[0] as u64).collect();
        assert_eq!(mine, (0..=ticks).collect::<Vec<u64>>(), "robot {id}: ticks missing from trajectories.csv");
    }
    let log = stmr_rundir::runlog::read_log(std::fs::File::open(run.join("run.log")).unwrap()).unwrap();
    assert!(log.error.is_none(), "run.log is damaged: {:?}", log.error);
    let logged: Vec<(u64, u32, String)> = log
        .records
        .iter()
        .filter_map(|r| match r {
            stmr_rundir::runlog::Record::Event { tick, agent, kind, .. } => Some((*tick, *agent, kind.clone())),
            _ => None,
        })
        .collect();
    let summarised: Vec<(u64, u32, String)> = sum["runtime"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["tick"].as_u64().unwrap(), e["agent"].as_u64().unwrap() as u32, e["kind"].as_str().unwrap().into()))
        .collect();
    assert_eq!(logged, summarised, "the run log's events are not the summary's");
    sum
}

/// The kinds of robot `id`'s events, in order.
fn kinds_of(sum: &serde_json::Value, id: u32) -> Vec<String> {
    sum["runtime"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["agent"] == id)
        .map(|e| e["kind"].as_str().unwrap().to_owned())
        .collect()
}

/// Three namespaces: the base station, the robots' bridges and the agents, each robot-side one
/// on its own link to the base station.
struct Lab {
    base: Netns,
    robots: Netns,
    agents: Netns,
    robot_link: Link,
    agent_link: Link,
}

fn lab() -> Lab {
    let (base, robots, agents) = (Netns::new("base"), Netns::new("robots"), Netns::new("agents"));
    let robot_link = Link::new(&base, &robots, 1);
    let agent_link = Link::new(&base, &agents, 2);
    Lab { base, robots, agents, robot_link, agent_link }
}

fn lab_plan(lab: &Lab, port: u16, seconds: f64) -> Plan<'_> {
    Plan {
        router: Host::In(&lab.base),
        listen: format!("tcp/0.0.0.0:{port}"),
        relay: Host::In(&lab.base),
        relay_connect: format!("tcp/127.0.0.1:{port}"),
        robots: Host::In(&lab.robots),
        robots_connect: format!("tcp/{}:{port}", lab.robot_link.addr_a),
        agents: Host::In(&lab.agents),
        agents_connect: format!("tcp/{}:{port}", lab.agent_link.addr_a),
        seconds,
    }
}

/// A namespace test's start: the lab and its 15 s site, every robot steered; `None` (said so)
/// where namespaces are unavailable. Hold the guard for the whole test.
fn lab_site(test: &str) -> Option<(std::sync::MutexGuard<'static, ()>, tempfile::TempDir, Lab, Site)> {
    if !or_skip(test) {
        return None;
    }
    let serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let lab = lab();
    let site = start(tmp.path(), &lab_plan(&lab, 7447, 15.0));
    site.wait_steered();
    Some((serial, tmp, lab, site))
}

#[test]
fn the_agents_link_cut_for_3_s_stops_every_robot_within_the_watchdog_and_they_resume_when_it_heals() {
    let Some((_serial, _tmp, lab, mut site)) = lab_site("netfaults::the_agents_link_cut_for_3_s") else { return };
    std::thread::sleep(Duration::from_secs(2));
    let from = unix_now();
    lab.agent_link.cut();
    std::thread::sleep(Duration::from_secs(3));
    let to = unix_now();
    lab.agent_link.heal();
    let status = site.finish();

    let run = site.dir.join("run");
    let sum = record_complete(&run);
    let mut resumes = Vec::new();
    for id in 0..ROBOTS {
        let (stop, resume) = held_and_resumed(&site, id, from, to);
        eprintln!(
            "robot {id}: stopped {:.0} ms after its last command, steered again {resume:.2} s after the heal",
            stop * 1e3
        );
        resumes.push(resume);
        let kinds = kinds_of(&sum, id);
        let w = kinds.iter().position(|k| k == "watchdog");
        let w = w.unwrap_or_else(|| panic!("robot {id}: no watchdog event in {kinds:?}"));
        assert!(kinds[w..].iter().any(|k| k == "resumed"), "robot {id}: held but never resumed: {kinds:?}");
    }
    // Three seconds of fifteen without commands is a degraded run, and it says so.
    assert!(!status.success(), "a run that missed 3 s of every agent's commands exited 0");
    assert_eq!(sum["healthy"], false);
    let problems = sum["runtime"]["problems"].to_string();
    assert!(problems.contains("agent-ticks missed"), "{problems}");
    assert!(!problems.contains("never back"), "{problems}");
    eprintln!(
        "resumed {:.2}–{:.2} s after the heal; {problems}",
        resumes.iter().copied().fold(f64::INFINITY, f64::min),
        resumes.iter().copied().fold(0.0, f64::max)
    );
}

/// Everything on loopback; the agents reach the router at `agents_connect`.
fn loopback_plan(port: u16, agents_connect: String, seconds: f64) -> Plan<'static> {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    Plan {
        router: Host::Here,
        listen: endpoint.clone(),
        relay: Host::Here,
        relay_connect: endpoint.clone(),
        robots: Host::Here,
        robots_connect: endpoint,
        agents: Host::Here,
        agents_connect,
        seconds,
    }
}

#[test]
fn agents_behind_100_ms_of_jittered_delay_still_steer_and_a_stall_is_held_by_the_watchdog() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let faults = Faults { delay: Duration::from_millis(100), jitter: Duration::from_millis(50), seed: 7 };
    let proxy = FaultProxy::start(([127, 0, 0, 1], port).into(), faults);
    let mut site = start(tmp.path(), &loopback_plan(port, proxy.endpoint(), 15.0));
    site.wait_steered();
    // Three seconds of delay alone: every robot is steered all along (its commands arrive every
    // tick, only late), so the watchdog never fires.
    let delayed_from = unix_now();
    std::thread::sleep(Duration::from_secs(3));
    let from = unix_now();
    for id in 0..ROBOTS {
        let cmds = site.commands_of(id);
        let window: Vec<&Received> = cmds.iter().filter(|c| c.0 >= delayed_from && c.0 < from).collect();
        assert!(window.iter().all(|c| moving(c)), "robot {id} was stopped under delay alone: {window:?}");
        let gaps = window.windows(2).map(|w| w[1].0 - w[0].0).fold(0.0, f64::max);
        assert!(gaps < WATCHDOG, "robot {id}: {gaps:.3} s without a command under delay alone");
    }
    proxy.stall(Duration::from_millis(1500));
    std::thread::sleep(Duration::from_millis(1500));
    let to = unix_now();
    let status = site.finish();
    let run = site.dir.join("run");
    let sum = record_complete(&run);
    for id in 0..ROBOTS {
        let (stop, resume) = held_and_resumed(&site, id, from, to);
        eprintln!(
            "robot {id}: stopped {:.0} ms after its last command, steered again {resume:.2} s after the stall",
            stop * 1e3
        );
        let kinds = kinds_of(&sum, id);
        assert_eq!(kinds.iter().filter(|k| *k == "watchdog").count(), 1, "robot {id}: {kinds:?}");
        assert!(kinds.iter().any(|k| k == "resumed"), "robot {id}: {kinds:?}");
    }
    eprintln!("status {status}; problems {}; latency {}", sum["runtime"]["problems"], sum["runtime"]["latency"]);
    assert!(proxy.bytes() > 10_000, "the agents' traffic did not go through the proxy");
}

#[test]
fn the_swarm_goes_on_when_its_router_is_killed_and_restarted() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut site = start(tmp.path(), &loopback_plan(port, endpoint.clone(), 15.0));
    site.wait_steered();
    std::thread::sleep(Duration::from_secs(2));
    let from = unix_now();
    let mut router = site.router.take().unwrap();
    router.signal("KILL");
    let _ = router.wait_for(Duration::from_secs(5));
    std::thread::sleep(Duration::from_secs(1));
    let router = Reaped::spawn("stmr", &["router", "--listen", &endpoint], Some(&site.dir.join("router-2.log")));
    let to = unix_now();
    site.router = Some(router);
    let status = site.finish();
    let run = site.dir.join("run");
    let sum = record_complete(&run);
    for id in 0..ROBOTS {
        let cmds = site.commands_of(id);
        let again = cmds.iter().find(|c| c.0 > to && moving(c));
        let again =
            again.unwrap_or_else(|| panic!("robot {id} was never steered again after the restart:\n{}", site.logs()));
        // While there was no router nothing reached the robot, not even the relay's stop (that
        // is the robot's own command timeout's job: deploy/README).
        assert!(
            !cmds.iter().any(|c| c.0 > from + 0.1 && c.0 < to),
            "robot {id} got a command while there was no router"
        );
        let kinds = kinds_of(&sum, id);
        eprintln!("robot {id}: steered again {:.2} s after the restart; events {kinds:?}", again.0 - to);
        // Lost once (the restarted router's replay of every token's departure is no new loss),
        // then resumed.
        assert_eq!(kinds.iter().filter(|k| *k == "lost").count(), 1, "robot {id}: {kinds:?}");
        let lost = kinds.iter().position(|k| k == "lost").unwrap();
        assert!(kinds[lost..].iter().any(|k| k == "resumed"), "robot {id}: {kinds:?}");
    }
    let problems = sum["runtime"]["problems"].to_string();
    assert!(!problems.contains("never back"), "{problems}");
    eprintln!("status {status}; problems {problems}");
}

#[test]
fn a_starved_robot_link_holds_the_robots_while_their_odometry_lags_and_a_slow_one_does_not() {
    let Some((_serial, _tmp, lab, mut site)) = lab_site("netfaults::a_starved_robot_link") else { return };
    // 1 Mbit/s carries the five robots' odometry (about 0.45 Mbit/s with Zenoh's framing): a
    // slow link, and nothing happens.
    let slow = unix_now();
    lab.robot_link.throttle("1mbit", "16kb", "100ms");
    std::thread::sleep(Duration::from_secs(3));
    // 200 kbit/s does not, and a 2 s queue holds what does not pass: the odometry arrives later
    // and later, the relay sees how late (from its stamps) and holds every robot.
    let from = unix_now();
    lab.robot_link.throttle("200kbit", "4kb", "2s");
    std::thread::sleep(Duration::from_secs(3));
    let to = unix_now();
    lab.robot_link.unthrottle();
    let _ = site.finish();
    let run = site.dir.join("run");
    let sum = record_complete(&run);
    for id in 0..ROBOTS {
        let cmds = site.commands_of(id);
        let slow_phase: Vec<&Received> = cmds.iter().filter(|c| c.0 > slow + 0.2 && c.0 < from).collect();
        assert!(slow_phase.len() > 40 && slow_phase.iter().all(|c| moving(c)), "robot {id} held on a slow link");
        // Held during the starved phase: from its first zero on, nothing but zeros until it ends.
        let stop = cmds.iter().find(|c| c.0 > from && !moving(c));
        let stop = stop.unwrap_or_else(|| panic!("robot {id} was never held on a starved link:\n{}", site.logs()));
        assert!(stop.0 < to, "robot {id}: held only {:.2} s after the starved phase", stop.0 - to);
        let early = cmds.iter().find(|c| c.0 > stop.0 && c.0 < to && moving(c));
        assert!(early.is_none(), "robot {id} moved on lagging odometry at {:.2} s", early.unwrap().0 - from);
        let again = cmds.iter().find(|c| c.0 > stop.0 && moving(c));
        let again = again.unwrap_or_else(|| panic!("robot {id} never resumed"));
        eprintln!(
            "robot {id}: held {:.2} s into the starved phase, resumed {:.2} s after it",
            stop.0 - from,
            again.0 - to
        );
        let kinds = kinds_of(&sum, id);
        assert_eq!(kinds, ["odometry-lost", "resumed"], "robot {id}");
    }
    let events = sum["runtime"]["events"].as_array().unwrap();
    assert!(events.iter().all(|e| e["detail"].as_str().unwrap().contains("odometry") || e["kind"] == "resumed"));
}
