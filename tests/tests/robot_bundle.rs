//! The agent on the robot: `stmr-agent` cross-built for a Raspberry Pi's Ubuntu arm64
//! (`aarch64-unknown-linux-gnu`), bundled by `stmr deploy bundle`, installed from its archive
//! into a temporary root by the bundle's own `install.sh`, and run from there under qemu-user
//! against a local router, steering a fake Turtlebot through the relay.
//!
//! The cross toolchain is provisioned here as the Python packages are: the Rust target with
//! `rustup target add`, and, as root on Debian or Ubuntu, `gcc-aarch64-linux-gnu` and
//! `qemu-user-static` with apt. Where that cannot be done the test says so and is skipped, or
//! fails with `STMR_CROSS=require` (as CI sets it).
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use stmr_tests::{Reaped, bin, free_port, serial, wait_until};

const TARGET: &str = "aarch64-unknown-linux-gnu";

fn have(tool: &str) -> bool {
    Command::new("sh").arg("-c").arg(format!("command -v {tool}")).output().is_ok_and(|o| o.status.success())
}

fn run(cmd: &mut Command, what: &str) -> Result<(), String> {
    let o = cmd.output().map_err(|e| format!("{what}: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!("{what} failed: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
    }
}

/// The cross toolchain and qemu, installed when they can be.
fn provision() -> Result<(), String> {
    if !have("aarch64-linux-gnu-gcc") || !have("qemu-aarch64-static") {
        let root = Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0"));
        if !(root && have("apt-get")) {
            return Err("aarch64-linux-gnu-gcc or qemu-aarch64-static is missing, and apt-get cannot run here \
                        (install gcc-aarch64-linux-gnu and qemu-user-static)"
                .into());
        }
        let mut apt = Command::new("apt-get");
        apt.args([
            "install",
            "-y",
            "--no-install-recommends",
            "gcc-aarch64-linux-gnu",
            "libc6-dev-arm64-cross",
            "qemu-user-static",
        ])
        .env("DEBIAN_FRONTEND", "noninteractive");
        if run(&mut apt, "apt-get install").is_err() {
            run(Command::new("apt-get").arg("update"), "apt-get update")?;
            run(&mut apt, "apt-get install")?;
        }
    }
    let installed = Command::new("rustup").args(["target", "list", "--installed"]).output();
    let installed = installed.map(|o| String::from_utf8_lossy(&o.stdout).contains(TARGET)).unwrap_or(false);
    if !installed {
        run(Command::new("rustup").args(["target", "add", TARGET]), "rustup target add")?;
    }
    Ok(())
}

/// The workspace root (this crate's parent).
fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// `stmr-agent` for the robot, built into `target/cross/` (a target directory of its own, so the
/// build does not wait on the one `cargo test` holds).
fn cross_agent() -> PathBuf {
    let ws = workspace();
    let target_dir = ws.join("target/cross");
    let o = Command::new(env!("CARGO"))
        .args(["build", "--locked", "--target", TARGET, "-p", "stmr-agent", "--bin", "stmr-agent"])
        .env("CARGO_TARGET_DIR", &target_dir)
        .current_dir(&ws)
        .output()
        .unwrap();
    assert!(o.status.success(), "cross build failed:\n{}", String::from_utf8_lossy(&o.stderr));
    target_dir.join(TARGET).join("debug/stmr-agent")
}

/// The variables of an `EnvironmentFile` (KEY=VALUE, optionally double-quoted, # comments).
fn environment(path: &Path) -> Vec<(String, String)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim_start().starts_with('#') && l.contains('='))
        .map(|l| {
            let (k, v) = l.split_once('=').unwrap();
            (k.trim().to_owned(), v.trim().trim_matches('"').to_owned())
        })
        .collect()
}

#[test]
fn an_arm64_agent_installed_from_its_bundle_steers_a_robot_under_qemu() {
    const TEST: &str = "robot_bundle::an_arm64_agent_installed_from_its_bundle_steers_a_robot_under_qemu";
    if let Err(why) = provision() {
        assert!(std::env::var("STMR_CROSS").as_deref() != Ok("require"), "{TEST}: STMR_CROSS=require, but {why}");
        // Straight to the terminal: libtest shows a passing test's captured output to no one.
        let _ = writeln!(std::io::stderr(), "SKIPPED {TEST}: {why}");
        return;
    }
    let agent = cross_agent();
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // Two robots of the shipped fleet on a loopback router: robot 0 runs the arm64 agent.
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let text = std::fs::read_to_string(workspace().join("deploy/fleets/turtlebot-5.toml")).unwrap();
    let two = text.split("[[robots]]").take(3).collect::<Vec<_>>().join("[[robots]]");
    let fleet = two
        .replace("tcp/192.168.1.10:7447", &endpoint)
        .replace("scenario = \"turtlebot-5\"", "scenario = \"turtlebot-5\"\nset = [\"duration=6.0\"]");
    let fleet_path = dir.join("fleet.toml");
    std::fs::write(&fleet_path, fleet).unwrap();
    let f = fleet_path.to_str().unwrap();

    // The bundles, robot 0's archive unpacked and installed into a root of its own.
    let out = dir.join("bundles");
    let o = Command::new(bin("stmr"))
        .args(["deploy", "bundle", f, "--insecure", "--target", TARGET, "--out"])
        .arg(&out)
        .arg("--agent")
        .arg(&agent)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let unpacked = dir.join("unpacked");
    std::fs::create_dir_all(&unpacked).unwrap();
    let tar = Command::new("tar").arg("xzf").arg(out.join("robot-0.tar.gz")).arg("-C").arg(&unpacked).status().unwrap();
    assert!(tar.success());
    let root = dir.join("root");
    let o = Command::new(unpacked.join("robot-0/install.sh")).arg("--root").arg(&root).output().unwrap();
    assert!(
        o.status.success(),
        "install.sh: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let installed = root.join("usr/local/bin/stmr-agent");
    let elf = std::fs::read(&installed).unwrap();
    // An ELF for AArch64 (e_machine 183), not this machine's.
    assert_eq!((&elf[..4], u16::from_le_bytes([elf[18], elf[19]])), (&b"\x7fELF"[..], 183));

    let _router = Reaped::spawn("stmr", &["router", "--listen", &endpoint], Some(&dir.join("router.log")));
    let fake_out = dir.join("fake");
    let _fake = Reaped::spawn("stmr-world", &["fake-robots", "--fleet", f, "--out", fake_out.to_str().unwrap()], None);
    let run_dir = dir.join("run");
    let relay_log = dir.join("relay.log");
    let mut relay = Reaped::spawn(
        "stmr-world",
        &["relay", "--fleet", f, "--out", run_dir.to_str().unwrap(), "--start-timeout", "120", "--insecure"],
        Some(&relay_log),
    );
    let _host_agent = Reaped::spawn("stmr-agent", &["--id", "1", "--fleet", f, "--exit-when-done"], None);
    // Robot 0's agent as its unit starts it, from the installed files, under qemu.
    let env = environment(&root.join("etc/stmr/agent.env"));
    let var = |k: &str| env.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone()).unwrap();
    let config = root.join("etc/stmr/zenoh-client.json5");
    let args = [
        "-L",
        "/usr/aarch64-linux-gnu",
        installed.to_str().unwrap(),
        "--id",
        &var("STMR_ID"),
        "--connect",
        &var("STMR_CONNECT"),
        "--swarm",
        &var("STMR_SWARM"),
        "--config",
        config.to_str().unwrap(),
        "--exit-when-done",
    ];
    let env_refs: Vec<(&str, &str)> = env.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    let arm_log = dir.join("arm-agent.log");
    let mut arm = Reaped::spawn_program("qemu-aarch64-static", &args, &env_refs, Some(&arm_log));

    let status = relay.wait_for(Duration::from_secs(180)).expect("the relay did not finish");
    let log = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    assert!(log(&relay_log).contains("world finished"), "{}\n--- arm agent\n{}", log(&relay_log), log(&arm_log));
    let arm_status = arm.wait_for(Duration::from_secs(30));
    assert!(arm_status.is_some_and(|s| s.success()), "the arm64 agent: {arm_status:?}\n{}", log(&arm_log));
    // Robot 0 was steered by its agent, within its limits, and stopped at the end.
    assert!(wait_until(Duration::from_secs(3), || log(&fake_out.join("commands.csv")).lines().count() > 10));
    let cmds: Vec<(f64, f64)> = log(&fake_out.join("commands.csv"))
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
            (c[1] == 0.0).then_some((c[2], c[3]))
        })
        .collect();
    let moving = cmds.iter().filter(|(v, w)| *v != 0.0 || *w != 0.0).count();
    assert!(moving >= 20, "robot 0 got {moving} moving commands of {}:\n{}", cmds.len(), log(&arm_log));
    assert!(cmds.iter().all(|(v, w)| v.abs() <= 0.22 && w.abs() <= 2.84), "a command beyond the Burger's limits");
    assert_eq!(cmds.last().copied(), Some((0.0, 0.0)), "robot 0 was left moving");
    eprintln!("relay {status}; robot 0: {moving} moving commands of {} from the arm64 agent", cmds.len());
}
