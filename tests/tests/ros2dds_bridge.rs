//! The rendered zenoh-bridge-ros2dds configs against a real bridge and real DDS robots.
//!
//! `stmr deploy render` writes each robot's `zenoh-bridge-ros2dds.json5` and its unit. Here they
//! run as on a robot: the real plugin (`zenoh-plugin-ros2dds` 1.10.2, built from
//! `tests/ros2dds/` into `target/ros2dds/` with CycloneDDS from source), started by the unit's
//! command line with the unit's environment, in front of a real DDS participant playing the
//! Turtlebot (`tests/python/dds_robot.py`, CycloneDDS's Python binding). The relay and the agents
//! run from the rendered files too. The path under test:
//!
//! DDS `rt/odom` → bridge → Zenoh `tb<k>/odom` → relay → agents → relay → Zenoh `tb<k>/cmd_vel`
//! → bridge → DDS `rt/cmd_vel` → the robot.
//!
//! Everything stays on loopback: the router on a free port (multicast scouting off everywhere, as
//! rendered), and DDS on 127.0.0.1 without multicast (unicast discovery to 127.0.0.1), each robot
//! on a DDS domain of its own picked for this test process.
//!
//! Needs a C and C++ compiler for the first build (several minutes: CycloneDDS and zenoh);
//! cmake and libclang come from PyPI (`tests/python/requirements-ros2dds.txt`). Without them the
//! test fails and says why; it never passes silently.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;
use stmr_config::fleet::{CmdVelType, Fleet};
use stmr_tests::{Reaped, bin, csv_rows, free_port, python_env, serial, summary, target_dir, wait_until};

/// The run's length (s): the built-in `turtlebot-5` scenario (dt = 0.05 s) shortened.
const SECONDS: f64 = 8.0;

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs_f64()
}

/// The last `n` lines of a file (for failure messages).
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Fails with `what` when `program --version` cannot run.
fn require_tool(program: &str, what: &str) {
    let ok = Command::new(program)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "`{program} --version` failed: building the zenoh-bridge-ros2dds harness needs {what}");
}

/// The bridge harness (`tests/ros2dds/`), built if needed into `target/ros2dds/` (debug) with
/// cmake and libclang from the virtual environment of `python`. Test binaries running at once
/// wait for one another on a file lock.
fn bridge_harness(python: &Path) -> PathBuf {
    let env = python.parent().and_then(Path::parent).unwrap().to_path_buf();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_owned());
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".to_owned());
    require_tool(&cc, "a C compiler (CycloneDDS is built from source; `apt install build-essential`)");
    require_tool(&cxx, "a C++ compiler (CycloneDDS's CMake project enables C++; `apt install g++`)");
    let cmake = env.join("bin/cmake");
    assert!(
        cmake.is_file(),
        "{} missing: the cmake wheel of requirements-ros2dds.txt did not install",
        cmake.display()
    );
    // The libclang wheel ships libclang.so in site-packages/clang/native.
    let libclang = std::fs::read_dir(env.join("lib"))
        .unwrap()
        .flatten()
        .map(|d| d.path().join("site-packages/clang/native"))
        .find(|d| d.join("libclang.so").is_file())
        .unwrap_or_else(|| panic!("no libclang.so under {}/lib/*/site-packages/clang/native", env.display()));
    // That libclang comes without clang's own headers (stddef.h, …): bindgen gets the C
    // compiler's.
    let o = Command::new(&cc).arg("-print-file-name=include").output().unwrap();
    let cc_include = String::from_utf8_lossy(&o.stdout).trim().to_owned();
    assert!(
        Path::new(&cc_include).join("stddef.h").is_file(),
        "`{cc} -print-file-name=include` gave {cc_include:?}, which has no stddef.h (bindgen needs one)"
    );
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("ros2dds/Cargo.toml");
    let target = target_dir().join("ros2dds");
    std::fs::create_dir_all(&target).unwrap();
    let lock = std::fs::File::create(target_dir().join("ros2dds.lock")).unwrap();
    lock.lock().unwrap();
    let path = std::env::var_os("PATH").unwrap_or_default();
    let mut paths = vec![env.join("bin")];
    paths.extend(std::env::split_paths(&path));
    let log = target.join("build.log");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(cargo);
    // The harness is its own package: the variables cargo set for this test's package must not
    // leak into its build (cargo's own configuration variables, CARGO_HOME, CARGO_NET_… stay).
    for (k, _) in std::env::vars_os() {
        let set_for_this_package =
            ["CARGO_PKG_", "CARGO_BIN_", "CARGO_MANIFEST_", "CARGO_CRATE_", "CARGO_TARGET_TMPDIR"]
                .iter()
                .any(|p| k.to_str().is_some_and(|k| k.starts_with(p)));
        if set_for_this_package || k == "CARGO_PRIMARY_PACKAGE" || k == "CARGO_RUSTC_CURRENT_DIR" {
            cmd.env_remove(k);
        }
    }
    let log_file = std::fs::File::create(&log).unwrap();
    cmd.args(["build", "--locked", "--manifest-path"])
        .arg(&manifest)
        .env("CARGO_TARGET_DIR", &target)
        .env("PATH", std::env::join_paths(paths).unwrap())
        .env("LIBCLANG_PATH", &libclang)
        .env("BINDGEN_EXTRA_CLANG_ARGS", format!("-isystem {cc_include}"))
        .stdin(Stdio::null())
        .stdout(log_file.try_clone().unwrap())
        .stderr(log_file);
    let exe = target.join("debug/stmr-ros2dds-bridge");
    if !exe.is_file() {
        eprintln!("building the zenoh-bridge-ros2dds harness (CycloneDDS and zenoh from source: minutes)…");
    }
    let started = Instant::now();
    let status = cmd.status().expect("running cargo");
    assert!(
        status.success(),
        "building tests/ros2dds (the zenoh-bridge-ros2dds harness) failed ({status}); {}:\n{}",
        log.display(),
        tail(&log, 60)
    );
    eprintln!("zenoh-bridge-ros2dds harness ready ({:.1} s)", started.elapsed().as_secs_f64());
    assert!(exe.is_file(), "{} missing after its build", exe.display());
    exe
}

/// What systemd would run for a rendered unit: `ExecStart`'s words, `${VAR}`s substituted from
/// its `Environment=` lines and the `EnvironmentFile`'s text, and that environment.
fn unit_exec(unit: &str, env_file: Option<&str>) -> (Vec<String>, Vec<(String, String)>) {
    let unquote = |v: &str| v.trim().trim_matches('"').to_owned();
    let mut env = Vec::new();
    for line in unit.lines() {
        if let Some((k, v)) = line.strip_prefix("Environment=").and_then(|kv| kv.split_once('=')) {
            env.push((k.to_owned(), unquote(v)));
        }
    }
    for line in env_file.unwrap_or_default().lines().filter(|l| !l.starts_with('#')) {
        if let Some((k, v)) = line.split_once('=') {
            env.push((k.trim().to_owned(), unquote(v)));
        }
    }
    let exec = unit.lines().find_map(|l| l.strip_prefix("ExecStart=")).expect("ExecStart");
    let argv = exec
        .split_whitespace()
        .map(|w| {
            let mut w = w.to_owned();
            for (k, v) in &env {
                w = w.replace(&format!("${{{k}}}"), v);
            }
            assert!(!w.contains("${"), "{w}: not in the unit's environment");
            w
        })
        .collect();
    (argv, env)
}

/// A rendered unit's command on this machine: its program replaced by `program` (the unit must
/// name `installed`), and `/etc/stmr/` (where the rendered files are installed) by `etc`.
fn local_command(argv: &[String], installed: &str, program: &Path, etc: &Path) -> Vec<String> {
    assert_eq!(argv[0], installed, "{argv:?}");
    let etc = format!("{}/", etc.display());
    std::iter::once(program.display().to_string())
        .chain(argv[1..].iter().map(|a| a.replace("/etc/stmr/", &etc)))
        .collect()
}

/// A two-robot fleet modelled on `deploy/fleets/turtlebot-5.toml`: robot 0 a Humble Turtlebot
/// (`Twist`), robot 1 a Jazzy one (`TwistStamped`), each on its own DDS domain, facing each other
/// 1.6 m apart.
fn fleet_text(port: u16, domains: [u32; 2]) -> String {
    format!(
        r#"# Two Turtlebot3 Burgers behind real zenoh-bridge-ros2dds (tests/tests/ros2dds_bridge.rs).
swarm = "turtlebot"
router = "tcp/127.0.0.1:{port}"
scenario = "turtlebot-5"
set = ["duration={SECONDS:?}"]
watchdog_ms = 500
odom_timeout_ms = 500
mapping = "ros2dds"
cmd_vel = "twist"

[limits]
v_max = 0.22
omega_max = 2.84

[[robots]]
id = 0
namespace = "/tb0"
host = "tb0.local"
domain_id = {d0}
offset = {{ x = 0.8, y = 0.0, theta = 1.5707963267948966 }}

[[robots]]
id = 1
namespace = "/tb1"
host = "tb1.local"
domain_id = {d1}
cmd_vel = "twist-stamped"
offset = {{ x = -0.8, y = 0.0, theta = -1.5707963267948966 }}
"#,
        d0 = domains[0],
        d1 = domains[1]
    )
}

/// CycloneDDS on loopback only: interface 127.0.0.1, no multicast, unicast discovery to
/// 127.0.0.1 (participant indices found automatically, so peers' ports are known).
const CYCLONEDDS_LOOPBACK: &str = "<CycloneDDS><Domain Id=\"any\"><General><Interfaces>\
    <NetworkInterface address=\"127.0.0.1\"/></Interfaces><AllowMulticast>false</AllowMulticast></General>\
    <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>\
    <Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>";

/// The JSON lines of a robot's log (a last line still being written is skipped).
fn robot_log(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path).unwrap_or_default().lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}

fn of_kind<'a>(log: &'a [Value], kind: &str) -> impl Iterator<Item = &'a Value> {
    log.iter().filter(move |l| l["kind"] == kind)
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

/// "Install" machine `machine` (`base`, `robot-<k>`) of the rendered site `out` into
/// `root/<machine>/`: its files copied, and `/etc/stmr/` (where they would be installed) in them
/// replaced by that directory.
fn install(out: &Path, machine: &str, root: &Path) -> PathBuf {
    fn copy(from: &Path, to: &Path, etc: &str) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap().flatten() {
            let (src, dst) = (e.path(), to.join(e.file_name()));
            if src.is_dir() {
                copy(&src, &dst, etc);
            } else {
                let text = std::fs::read_to_string(&src).unwrap();
                std::fs::write(&dst, text.replace("/etc/stmr/", etc)).unwrap();
            }
        }
    }
    let dir = root.join(machine);
    copy(&out.join(machine), &dir, &format!("{}/", dir.display()));
    dir
}

/// What a run of the site left behind for the checks.
struct Run {
    dir: PathBuf,
    fleet: Fleet,
    relay_started: f64,
    relay_ended: f64,
}

/// Renders the two-robot site (open, or secured with TLS and access control), installs every
/// machine's files, starts the router, the DDS robots, their bridges, the relay and the agents
/// as the rendered units do, and waits for the relay's run to end and the robots to be stopped.
fn run_site(dir: &Path, secured: bool) -> Run {
    let python = python_env("requirements-ros2dds.txt", "pyenv-ros2dds");
    let bridge = bridge_harness(&python);
    let port = free_port();
    // DDS domains of this test process (0..=232 are valid; each uses ports 7400 + 250·d + …).
    let d0 = 100 + 4 * (std::process::id() % 30) + if secured { 2 } else { 0 };
    let fleet_path = dir.join("fleet.toml");
    std::fs::write(&fleet_path, fleet_text(port, [d0, d0 + 1])).unwrap();
    let fleet = Fleet::from_toml_str(&std::fs::read_to_string(&fleet_path).unwrap(), "fleet.toml").unwrap();

    let out = dir.join("deploy");
    let mode: &[&str] = if secured { &["--tls-san", "127.0.0.1"] } else { &["--insecure"] };
    let o = Command::new(bin("stmr"))
        .args(["deploy", "render"])
        .args(mode)
        .arg(&fleet_path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "stmr deploy render: {}", String::from_utf8_lossy(&o.stderr));
    let root = dir.join("installed");
    let base = install(&out, "base", &root);
    let endpoint = format!("{}/127.0.0.1:{port}", if secured { "tls" } else { "tcp" });

    // The site router as its unit starts it, but listening on loopback only (the unit listens on
    // 0.0.0.0, every address of the base station).
    let unit = std::fs::read_to_string(base.join("stmr-router.service")).unwrap();
    let (argv, _) = unit_exec(&unit, None);
    let mut argv = local_command(&argv, "/usr/local/bin/stmr", &bin("stmr"), &base);
    for a in &mut argv {
        *a = a.replace("/0.0.0.0:", "/127.0.0.1:");
    }
    let router_config = base.join("zenoh-router.json5");
    let text = std::fs::read_to_string(&router_config).unwrap();
    std::fs::write(&router_config, text.replace("/0.0.0.0:", "/127.0.0.1:")).unwrap();
    let args: Vec<&str> = argv[1..].iter().map(String::as_str).collect();
    // The transport's debug messages say when zenoh-link-tls closed a link (see tls.rs).
    let log_env = [(
        "RUST_LOG",
        "warn,stmr=info,stmr_deploy=info,stmr_run=info,stmr_site=info,zenoh_transport::unicast::universal::link=debug",
    )];
    let _router = Reaped::spawn_program(&argv[0], &args, &log_env, Some(&dir.join("router.log")));

    // The robots: real DDS participants, un-namespaced `/odom` and `/cmd_vel` as a Turtlebot's
    // bringup has them (the bridge adds the namespace).
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/dds_robot.py");
    let dds_env = [("CYCLONEDDS_URI", CYCLONEDDS_LOOPBACK)];
    let mut robots = Vec::new();
    for r in &fleet.robots {
        let log = dir.join(format!("robot-{}.jsonl", r.id));
        let domain = r.domain_id.to_string();
        // The fleet's convention: a Humble Turtlebot3 takes Twist, a Jazzy one TwistStamped.
        let (cmd_type, distro, cmd_hash) = match r.cmd_vel {
            CmdVelType::Twist => ("twist", "humble", stmr_ros2::TWIST_HASH),
            CmdVelType::TwistStamped => ("twist-stamped", "jazzy", stmr_ros2::TWIST_STAMPED_HASH),
        };
        let args = [
            script.to_str().unwrap(),
            "--domain",
            &domain,
            "--ros-distro",
            distro,
            "--odom-hash",
            stmr_ros2::ODOMETRY_HASH,
            "--cmd-hash",
            cmd_hash,
            "--cmd-type",
            cmd_type,
            "--odom-topic",
            "/odom",
            "--cmd-topic",
            "/cmd_vel",
            "--log",
            log.to_str().unwrap(),
        ];
        robots.push(Reaped::spawn_program(&python, &args, &dds_env, Some(&dir.join(format!("robot-{}.out", r.id)))));
    }
    for r in &fleet.robots {
        assert!(
            wait_until(Duration::from_secs(30), || {
                of_kind(&robot_log(&dir.join(format!("robot-{}.jsonl", r.id))), "ready").next().is_some()
            }),
            "DDS robot {} never got ready:\n{}",
            r.id,
            tail(&dir.join(format!("robot-{}.out", r.id)), 30)
        );
    }

    // The bridges: each as its rendered unit starts it, with the unit's environment
    // (ROS_DOMAIN_ID) and the loopback DDS configuration.
    let mut bridges = Vec::new();
    for r in &fleet.robots {
        let etc = install(&out, &format!("robot-{}", r.id), &root);
        let config = std::fs::read_to_string(etc.join("zenoh-bridge-ros2dds.json5")).unwrap();
        // The fleet's router is this test's loopback router: the rendered connect endpoint needs
        // no adjustment.
        assert!(config.contains(&format!("\"{endpoint}\"")), "{config}");
        let unit = std::fs::read_to_string(etc.join("zenoh-bridge-ros2dds.service")).unwrap();
        let (argv, mut env) = unit_exec(&unit, None);
        assert!(env.contains(&("ROS_DOMAIN_ID".to_owned(), r.domain_id.to_string())), "{unit}");
        let argv = local_command(&argv, "/usr/bin/zenoh-bridge-ros2dds", &bridge, &etc);
        env.push(("CYCLONEDDS_URI".to_owned(), CYCLONEDDS_LOOPBACK.to_owned()));
        env.push(("RUST_LOG".to_owned(), "z=info,zenoh_plugin_ros2dds=debug".to_owned()));
        let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        let args: Vec<&str> = argv[1..].iter().map(String::as_str).collect();
        let log = dir.join(format!("bridge-{}.log", r.id));
        bridges.push(Reaped::spawn_program(&argv[0], &args, &env, Some(&log)));
    }

    // The relay as its unit starts it (`sh -c 'exec stmr-world relay … --out DIR'`), into a local
    // run directory; then the agents as their units start them.
    let unit = std::fs::read_to_string(base.join("stmr-relay.service")).unwrap();
    let exec = unit.lines().find_map(|l| l.strip_prefix("ExecStart=/bin/sh -c 'exec ")).expect("relay ExecStart");
    let words: Vec<String> = exec.split(" --out ").next().unwrap().split_whitespace().map(str::to_owned).collect();
    let mut argv = local_command(&words, "/usr/local/bin/stmr-world", &bin("stmr-world"), &base);
    let run = dir.join("run");
    argv.extend(["--out".to_owned(), run.display().to_string(), "--start-timeout".to_owned(), "60".to_owned()]);
    let relay_log = dir.join("relay.log");
    let args: Vec<&str> = argv[1..].iter().map(String::as_str).collect();
    let mut relay = Reaped::spawn_program(&argv[0], &args, &[], Some(&relay_log));
    let relay_started = unix_now();
    let mut agents = Vec::new();
    for r in &fleet.robots {
        let etc = root.join(format!("robot-{}", r.id));
        let unit = std::fs::read_to_string(etc.join("stmr-agent.service")).unwrap();
        let env_file = std::fs::read_to_string(etc.join("agent.env")).unwrap();
        let (argv, env) = unit_exec(&unit, Some(&env_file));
        let argv = local_command(&argv, "/usr/local/bin/stmr-agent", &bin("stmr-agent"), &etc);
        let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        let args: Vec<&str> = argv[1..].iter().map(String::as_str).collect();
        agents.push(Reaped::spawn_program(&argv[0], &args, &env, Some(&dir.join(format!("agent-{}.log", r.id)))));
    }

    let logs = || {
        let mut s = format!("relay:\n{}\nrouter:\n{}\n", tail(&relay_log, 30), tail(&dir.join("router.log"), 20));
        for r in &fleet.robots {
            s += &format!("bridge {}:\n{}\n", r.id, tail(&dir.join(format!("bridge-{}.log", r.id)), 40));
            s += &format!("robot {}:\n{}\n", r.id, tail(&dir.join(format!("robot-{}.out", r.id)), 10));
        }
        s
    };
    let relay_status = relay.wait_for(Duration::from_secs(120 + SECONDS as u64));
    let relay_ended = unix_now();
    assert!(relay_status.is_some_and(|s| s.success()), "relay: {relay_status:?}\n{}", logs());
    for (i, a) in agents.iter_mut().enumerate() {
        let status = a.wait_for(Duration::from_secs(10));
        assert!(status.is_some_and(|s| s.success()), "agent {i}: {status:?}");
    }
    // After the relay's end every robot is told to stop: its last command becomes zero.
    for r in &fleet.robots {
        let log = dir.join(format!("robot-{}.jsonl", r.id));
        let stopped = wait_until(Duration::from_secs(3), || {
            of_kind(&robot_log(&log), "cmd").last().is_some_and(|c| f(c, "v") == 0.0 && f(c, "w") == 0.0)
        });
        assert!(stopped, "robot {} was left moving after the relay ended:\n{}", r.id, logs());
    }
    // Anything still in flight arrives (and would be caught below) before the robots stop.
    std::thread::sleep(Duration::from_millis(300));
    if secured {
        // The patched zenoh-link-tls closes no secured link (docs/upstream/zenoh-link-tls-race.md).
        let router = std::fs::read_to_string(dir.join("router.log")).unwrap_or_default();
        assert!(!router.contains("handshake not complete"), "a secured link closed:\n{}", logs());
    }
    Run { dir: dir.to_path_buf(), fleet, relay_started, relay_ended }
}

/// The checks of a run: the relay's own record, and what each DDS robot received and published.
fn check(run: &Run) {
    let sum = summary(&run.dir.join("run"));
    assert_eq!(sum["runtime"]["mode"], "relay");
    let ticks = (SECONDS / 0.05).round() as u64;
    assert_eq!(sum["ticks"], ticks, "{sum}");
    eprintln!("relay: events {}, drops {}", sum["runtime"]["events"], sum["runtime"]["drops"]);
    assert_eq!(sum["runtime"]["dropped_total"], 0, "{}", sum["runtime"]);
    let events = sum["runtime"]["events"].as_array().unwrap();
    assert!(events.is_empty(), "nothing went wrong, yet: {events:?}");

    let traj = csv_rows(&run.dir.join("run/trajectories.csv"));
    for r in &run.fleet.robots {
        let log = robot_log(&run.dir.join(format!("robot-{}.jsonl", r.id)));
        let cmds: Vec<&Value> = of_kind(&log, "cmd").collect();
        let during: Vec<&Value> = cmds.iter().copied().filter(|c| f(c, "t") < run.relay_ended).collect();
        let after: Vec<&Value> = cmds.iter().copied().filter(|c| f(c, "t") >= run.relay_ended).collect();
        assert!(!during.is_empty(), "robot {} received no command over DDS", r.id);
        let (first_t, last_t) = (f(during[0], "t"), f(during[during.len() - 1], "t"));
        eprintln!(
            "robot {}: {} commands over DDS ({} after the relay's end), the first {:.2} s after the relay started, \
             max |v| {:.3}, max |ω| {:.3}",
            r.id,
            cmds.len(),
            after.len(),
            first_t - run.relay_started,
            cmds.iter().map(|c| f(c, "v").abs()).fold(0.0, f64::max),
            cmds.iter().map(|c| f(c, "w").abs()).fold(0.0, f64::max),
        );
        // One command a tick (20 Hz) for most of the run.
        assert!(during.len() as f64 >= 0.7 * SECONDS * 20.0, "robot {}: only {} commands", r.id, during.len());
        assert!(last_t - first_t >= 0.8 * SECONDS, "robot {}: commands over {} s only", r.id, last_t - first_t);
        let limits = &r.limits;
        for c in &cmds {
            let (v, w) = (f(c, "v"), f(c, "w"));
            assert!(v.abs() <= limits.v_max + 1e-12 && w.abs() <= limits.omega_max + 1e-12, "robot {}: {c}", r.id);
            // A planar command: nothing but linear.x and angular.z.
            let (lin, ang) = (c["linear"].as_array().unwrap(), c["angular"].as_array().unwrap());
            assert!(lin[1] == 0.0 && lin[2] == 0.0 && ang[0] == 0.0 && ang[1] == 0.0, "robot {}: {c}", r.id);
        }
        assert!(during.iter().any(|c| f(c, "v") > 0.05), "robot {} was never driven forward", r.id);
        assert!(during.iter().any(|c| f(c, "w").abs() > 1e-3), "robot {} was never steered", r.id);
        assert!(after.iter().all(|c| (f(c, "v"), f(c, "w")) == (0.0, 0.0)), "robot {}: moved after the end", r.id);
        // It moved, and every pose the relay recorded for it is one of its odometry samples
        // mapped into the arena by its offset (computed here, independently of the relay).
        let odom: Vec<(f64, f64, f64)> =
            of_kind(&log, "odom").map(|o| r.offset.to_arena(f(o, "x"), f(o, "y"), f(o, "theta"))).collect();
        let mine: Vec<&Vec<f64>> = traj.iter().filter(|t| t[2] == f64::from(r.id)).collect();
        assert_eq!(mine.len() as u64, ticks + 1, "robot {}", r.id);
        let (a, b) = (mine[0], mine[mine.len() - 1]);
        let travelled = (b[3] - a[3]).hypot(b[4] - a[4]);
        assert!(travelled > 0.3, "robot {} moved {travelled} m", r.id);
        for t in &mine {
            assert!(
                stmr_tests::pose_is_one_of(t[3], t[4], t[5], &odom),
                "robot {} tick {}: ({}, {}, {}) is none of its odometry samples",
                r.id,
                t[0],
                t[3],
                t[4],
                t[5]
            );
        }
    }
}

#[test]
fn an_open_site_steers_real_dds_robots_through_real_bridges_with_the_rendered_configs() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    check(&run_site(tmp.path(), false));
}

#[test]
fn a_secured_site_steers_real_dds_robots_through_real_bridges_with_the_rendered_configs() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    check(&run_site(tmp.path(), true));
}
