//! The distributed swarm end to end: real `stmr up`, `stmr-world`, `stmr-agent` and
//! `stmr-monitor` processes talking over Zenoh on loopback (each test on its own port, multicast
//! scouting off). Every process a test starts is reaped, even when the test fails.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::time::Duration;

use stmr_tests::{Reaped, assert_same_run, children, free_port, running, serial, signal, sim, summary, wait_until};

fn up(args: &[&str], out: &Path, log: &Path) -> Reaped {
    let mut a = vec!["up"];
    a.extend_from_slice(args);
    a.extend(["--out", out.to_str().unwrap()]);
    Reaped::spawn("stmr", &a, Some(log))
}

fn finish(mut p: Reaped, log: &Path, timeout: Duration) {
    let status = p.wait_for(timeout);
    let text = std::fs::read_to_string(log).unwrap_or_default();
    assert!(status.is_some_and(|s| s.success()), "stmr up failed ({status:?}):\n{text}");
}

#[test]
fn lockstep_processes_are_bit_identical_to_the_in_process_simulator() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    // The Turtlebot case also perceives through noise and latency (the agents' sensing), which
    // must be just as deterministic in the agent processes as in the simulator.
    let noisy: &[&str] =
        &["--set", "sensing.position_noise=0.02", "--set", "sensing.latency=0.1", "--set", "sensing.seed=3"];
    // And a vision range of 1 m (a few neighbours each, at 0.67 m mean spacing): each agent
    // receives its own near frame, or (forced) the whole frame, and decides the same either way.
    let ranged: &[&str] = &["--set", "sensing.range=1.0"];
    let ranged_full: &[&str] = &["--set", "sensing.range=1.0", "--set", "sensing.frames=full"];
    for (scenario, seconds, seed, extra) in [
        ("turtlebot-5", "15", "2", noisy),
        ("paper-sim-20", "10", "1", &[][..]),
        ("paper-sim-20", "10", "3", ranged),
        ("paper-sim-20", "10", "3", ranged_full),
    ] {
        let scenario_dir = if extra == ranged_full { "paper-sim-20-full" } else { scenario };
        let (dist, local) = (
            tmp.path().join(format!("{scenario_dir}-{seed}-up")),
            tmp.path().join(format!("{scenario_dir}-{seed}-sim")),
        );
        let log = tmp.path().join(format!("{scenario_dir}-{seed}.log"));
        // A loaded CI machine must not make an agent miss the 1 s default deadline: identity
        // needs every agent to answer every tick, however slowly.
        let args = [&[scenario, "--seconds", seconds, "--seed", seed, "--deadline-ms", "20000"][..], extra].concat();
        let p = up(&args, &dist, &log);
        finish(p, &log, Duration::from_secs(120));
        let duration = format!("duration={seconds}");
        sim(&[&[scenario, "--set", &duration, "--seed", seed][..], extra].concat(), &local);
        assert_same_run(&dist, &local);
        // The live monitor saw exactly what the world recorded…
        assert_eq!(
            std::fs::read(dist.join("live-metrics.csv")).unwrap(),
            std::fs::read(local.join("metrics.csv")).unwrap()
        );
        // …and the report recomputed from the world's run log says the same.
        let o = std::process::Command::new(stmr_tests::bin("stmr-monitor"))
            .arg("report")
            .arg(&dist)
            .arg("--force")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            std::fs::read(dist.join("report/metrics.csv")).unwrap(),
            std::fs::read(dist.join("metrics.csv")).unwrap()
        );
        let s = summary(&dist);
        assert_eq!(s["runtime"]["mode"], "lockstep");
        let lost = s["runtime"]["events"].as_array().unwrap().iter().filter(|e| e["kind"] != "joined").count();
        assert_eq!(lost, 0, "{}", s["runtime"]["events"]);
    }
    // The range is not a no-op: without it the same seed runs differently.
    let unlimited = tmp.path().join("paper-sim-20-3-unlimited");
    sim(&["paper-sim-20", "--set", "duration=10", "--seed", "3"], &unlimited);
    assert_ne!(
        std::fs::read(unlimited.join("trajectories.csv")).unwrap(),
        std::fs::read(tmp.path().join("paper-sim-20-3-sim/trajectories.csv")).unwrap()
    );
}

/// (tick, agent) → (v, omega) from a run's trajectories.
fn velocities(dir: &Path) -> Vec<(u64, u32, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[2].parse().unwrap(), f[6].parse().unwrap(), f[7].parse().unwrap())
        })
        .collect()
}

fn agent_pid(up_pid: u32, id: u32) -> Option<u32> {
    let needle = format!("--id {id} ");
    children(up_pid).into_iter().find(|(_, cmd)| cmd.contains("stmr-agent") && cmd.contains(&needle)).map(|(p, _)| p)
}

#[test]
fn a_killed_agent_is_stopped_while_the_rest_go_on_and_a_restarted_one_rejoins() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (out, log) = (tmp.path().join("run"), tmp.path().join("up.log"));
    let port = free_port();
    let p = up(&["turtlebot-5", "--realtime", "--seconds", "9", "--port", &port.to_string()], &out, &log);
    assert!(wait_until(Duration::from_secs(30), || agent_pid(p.pid(), 2).is_some()), "agent 2 never started");
    // Let the run get going, then kill agent 2 without warning.
    std::thread::sleep(Duration::from_secs(3));
    signal(agent_pid(p.pid(), 2).unwrap(), "KILL");
    std::thread::sleep(Duration::from_secs(2));
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let restarted =
        Reaped::spawn("stmr-agent", &["--id", "2", "--connect", &endpoint], Some(&tmp.path().join("agent-2.log")));
    let mut p = p;
    let status = p.wait_for(Duration::from_secs(60));
    drop(restarted);
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    // The run completes, and stmr up reports the agent it lost as a failed child.
    assert_eq!(status.and_then(|s| s.code()), Some(1), "{text}");
    assert!(text.contains("agent-2: signal: 9"), "{text}");

    let s = summary(&out);
    let events = s["runtime"]["events"].as_array().unwrap();
    let tick_of =
        |kind: &str| events.iter().find(|e| e["agent"] == 2 && e["kind"] == kind).and_then(|e| e["tick"].as_u64());
    let lost = tick_of("lost").unwrap_or_else(|| panic!("agent 2 was never reported lost: {events:?}"));
    let back = tick_of("rejoined").unwrap_or_else(|| panic!("agent 2 never rejoined: {events:?}"));
    assert!(lost > 20 && back > lost + 10, "lost at {lost}, back at {back}");
    let v = velocities(&out);
    let last = v.iter().map(|r| r.0).max().unwrap();
    assert_eq!(last, 180, "every tick is recorded");
    // From the tick after the loss until the restart, agent 2 does not move.
    for &(tick, agent, speed, omega) in &v {
        if agent == 2 && tick > lost + 1 && tick <= back {
            assert_eq!((speed, omega), (0.0, 0.0), "agent 2 moving at tick {tick}");
        }
        // The others keep their forward speed throughout.
        if agent != 2 && tick > 0 && tick < last {
            assert_eq!(speed, 0.11, "agent {agent} at tick {tick}");
        }
    }
    // After rejoining it moves again.
    assert!(
        v.iter().any(|&(tick, agent, speed, _)| agent == 2 && tick > back && speed == 0.11),
        "agent 2 never moved again"
    );
}

#[test]
fn stopping_stmr_up_leaves_no_child_process_behind() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    for sig in ["TERM", "KILL"] {
        let (out, log) = (tmp.path().join(sig), tmp.path().join(format!("{sig}.log")));
        let mut p = up(&["turtlebot-5", "--realtime", "--seconds", "120"], &out, &log);
        // world + monitor + 5 agents
        assert!(wait_until(Duration::from_secs(30), || children(p.pid()).len() == 7), "{:?}", children(p.pid()));
        std::thread::sleep(Duration::from_millis(500));
        let kids: Vec<u32> = children(p.pid()).into_iter().map(|(pid, _)| pid).collect();
        p.signal(sig);
        let status = p.wait_for(Duration::from_secs(10)).expect("stmr up did not exit");
        assert!(!status.success(), "an interrupted run is not a success");
        assert!(
            wait_until(Duration::from_secs(5), || kids.iter().all(|&k| !running(k))),
            "after SIGKILL/SIGTERM of stmr up these children are still running: {:?}",
            kids.iter().filter(|&&k| running(k)).collect::<Vec<_>>()
        );
    }
}

#[test]
fn two_swarms_on_one_router_do_not_see_each_other() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let listen = format!("tcp/127.0.0.1:{port}");
    let _router = Reaped::spawn("stmr", &["router", "--listen", &listen], Some(&tmp.path().join("router.log")));
    let runs = [("alpha", "paper-sim-20", "4"), ("beta", "turtlebot-5", "3")];
    let procs: Vec<_> = runs
        .iter()
        .map(|(swarm, scenario, seed)| {
            let out = tmp.path().join(swarm);
            let log = tmp.path().join(format!("{swarm}.log"));
            let p =
                up(&[scenario, "--seconds", "5", "--seed", seed, "--swarm", swarm, "--connect", &listen], &out, &log);
            (p, log)
        })
        .collect();
    for (p, log) in procs {
        finish(p, &log, Duration::from_secs(120));
    }
    for (swarm, scenario, seed) in runs {
        let local = tmp.path().join(format!("{swarm}-sim"));
        sim(&[scenario, "--set", "duration=5", "--seed", seed], &local);
        assert_same_run(&tmp.path().join(swarm), &local);
        assert_eq!(summary(&tmp.path().join(swarm))["runtime"]["dropped_total"], 0);
    }
}

#[test]
fn a_router_in_the_launcher_gives_the_same_run_as_a_router_in_the_world() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (dist, local, log) = (tmp.path().join("up"), tmp.path().join("sim"), tmp.path().join("up.log"));
    let p = up(
        &["turtlebot-5", "--seconds", "6", "--seed", "4", "--router", "launcher", "--deadline-ms", "20000"],
        &dist,
        &log,
    );
    finish(p, &log, Duration::from_secs(120));
    sim(&["turtlebot-5", "--set", "duration=6", "--seed", "4"], &local);
    assert_same_run(&dist, &local);
}

#[test]
fn agent_processes_measuring_flow_on_camera_images_give_stmr_sims_run() {
    // The camera's state (its last frame, its noise stream, frames at 10 Hz on 20 Hz ticks)
    // lives in each agent process; lockstep, they decide as the in-process simulator does.
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (dist, local, log) = (tmp.path().join("up"), tmp.path().join("sim"), tmp.path().join("up.log"));
    let camera = ["--set", "render.flow=image", "--set", "camera.rate=10", "--set", "camera.algorithm=lucas-kanade"];
    let p = up(&[&["turtlebot-5", "--seconds", "4", "--seed", "2"][..], &camera[..]].concat(), &dist, &log);
    finish(p, &log, Duration::from_secs(120));
    sim(&[&["turtlebot-5", "--set", "duration=4", "--seed", "2"][..], &camera[..]].concat(), &local);
    assert_same_run(&dist, &local);
    let summary = summary(&dist);
    assert_eq!(summary["scenario"]["render"]["flow"], "image");
    assert_eq!(summary["scenario"]["camera"]["algorithm"], "lucas-kanade");
}

/// The names of process `pid`'s threads, and its environment.
fn threads_and_env(pid: u32) -> (Vec<String>, Vec<String>) {
    let tasks =
        std::fs::read_dir(format!("/proc/{pid}/task")).map(|d| d.flatten().collect::<Vec<_>>()).unwrap_or_default();
    let names =
        tasks.iter().filter_map(|t| std::fs::read_to_string(t.path().join("comm")).ok()).map(|s| s.trim().to_owned());
    let env = std::fs::read(format!("/proc/{pid}/environ")).unwrap_or_default();
    let env = env.split(|&b| b == 0).map(|v| String::from_utf8_lossy(v).into_owned()).collect();
    (names.collect(), env)
}

#[test]
fn an_agent_runs_zenoh_on_one_thread_unless_its_user_says_otherwise() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let own = "(rx: (worker_threads: 2))";
    for user in [None, Some(own)] {
        let tag = if user.is_some() { "user" } else { "default" };
        let (out, log) = (tmp.path().join(tag), tmp.path().join(format!("{tag}.log")));
        let args = ["up", "turtlebot-5", "--realtime", "--seconds", "5", "--out", out.to_str().unwrap()];
        let env: Vec<(&str, &str)> = user.map(|v| ("ZENOH_RUNTIME", v)).into_iter().collect();
        let p = Reaped::spawn_with_env("stmr", &args, &env, Some(&log));
        // Once agent 0 is connected and deciding, its threads are all there.
        assert!(
            wait_until(Duration::from_secs(30), || agent_pid(p.pid(), 0)
                .is_some_and(|a| threads_and_env(a).0.iter().any(|t| t == "app-0"))),
            "agent 0 never ran"
        );
        std::thread::sleep(Duration::from_secs(2));
        let (threads, env) = threads_and_env(agent_pid(p.pid(), 0).unwrap());
        let zenoh_rx = threads.iter().any(|t| t.starts_with("rx-"));
        match user {
            None => {
                assert!(env.iter().any(|v| v.starts_with("ZENOH_RUNTIME=(rx: (handover: app)")), "{env:?}");
                // Receive, transmit, accept and timers all on the one application thread.
                for other in ["rx-", "tx-", "acc-", "net-"] {
                    assert!(!threads.iter().any(|t| t.starts_with(other)), "{threads:?}");
                }
            }
            Some(v) => {
                assert!(env.contains(&format!("ZENOH_RUNTIME={v}")), "{env:?}");
                assert!(zenoh_rx, "the user's own runtimes: {threads:?}");
            }
        }
        finish(p, &log, Duration::from_secs(60));
    }
}

#[test]
fn ctrl_c_stops_the_run_with_status_130_and_blames_no_agent() {
    use std::os::unix::process::CommandExt as _;
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (out, log) = (tmp.path().join("run"), tmp.path().join("up.log"));
    let f = std::fs::File::create(&log).unwrap();
    // Its own process group, as a terminal's foreground job: Ctrl-C reaches every process in it.
    let child = std::process::Command::new(stmr_tests::bin("stmr"))
        .args(["up", "turtlebot-5", "--realtime", "--seconds", "120", "--out", out.to_str().unwrap()])
        .stdin(std::process::Stdio::null())
        .stdout(f.try_clone().unwrap())
        .stderr(f)
        .process_group(0)
        .spawn()
        .unwrap();
    let pgid = child.id();
    let mut p = Reaped(child);
    // Whatever happens, nothing of the group outlives the test.
    struct Group(u32);
    impl Drop for Group {
        fn drop(&mut self) {
            let _ = std::process::Command::new("kill").args(["-KILL", "--", &format!("-{}", self.0)]).status();
        }
    }
    let _group = Group(pgid);
    assert!(wait_until(Duration::from_secs(30), || children(p.pid()).len() == 7), "{:?}", children(p.pid()));
    std::thread::sleep(Duration::from_secs(2));
    let ok = std::process::Command::new("kill").args(["-INT", "--", &format!("-{pgid}")]).status().unwrap();
    assert!(ok.success());
    let status = p.wait_for(Duration::from_secs(20)).expect("stmr up did not exit");
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(status.code(), Some(130), "{text}");
    assert_eq!(text.matches("interrupted").count(), 1, "said once: {text}");
    assert!(text.contains("interrupted: ticks 0–"), "{text}");
    assert!(!text.contains("failed") && !text.contains("never back") && !text.contains("degraded"), "{text}");
    assert!(out.join("summary.json").is_file());
}
