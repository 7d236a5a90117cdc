//! Helpers for the end-to-end tests in `tests/`: the workspace's real binaries, child processes
//! that are always reaped, and process discovery through `/proc`.
//!
//! `cargo test --workspace` builds every binary before it runs any test (each binary's package
//! has integration tests, which makes cargo build it).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test support: failures are test failures

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub mod netns;
pub mod proxy;

/// Path of a workspace binary, next to the running test executable (`target/<profile>/`).
///
/// # Panics
/// When the binary has not been built (run `cargo test --workspace`, or `cargo build` first).
#[must_use]
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target directory");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.is_file(),
        "{} is not built: run `cargo test --workspace` (or `cargo build --bins`) first",
        path.display()
    );
    path
}

/// The workspace's `target/` directory (of the running test executable).
#[must_use]
pub fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target
    exe.ancestors().nth(3).expect("target directory").to_path_buf()
}

/// A Python interpreter with the tests' pinned packages (`tests/python/requirements.txt`):
/// a virtual environment under `target/pyenv/`, made on first use and reused while the
/// requirements are unchanged. Concurrent tests (and test binaries) wait for one another on a
/// file lock, so it is made once.
///
/// # Panics
/// When `python3` is missing or the packages cannot be installed: the message says which, with
/// pip's own output. Tests that need Python fail then; they never pass silently.
#[must_use]
pub fn python() -> PathBuf {
    python_env("requirements.txt", "pyenv")
}

/// [`python`] for another requirements file of `tests/python/`, in its own virtual environment
/// `target/<env>/` (made, locked and reused the same way).
///
/// # Panics
/// As [`python`].
#[must_use]
pub fn python_env(requirements: &str, env: &str) -> PathBuf {
    let requirements_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("python").join(requirements);
    let text =
        std::fs::read_to_string(&requirements_path).unwrap_or_else(|e| panic!("{}: {e}", requirements_path.display()));
    let target = target_dir();
    let dir = target.join(env);
    let python = dir.join("bin/python3");
    let stamp = dir.join("stmr-requirements.txt");
    let lock_path = target.join(format!("{env}.lock"));
    let lock = std::fs::File::create(&lock_path).unwrap_or_else(|e| panic!("creating {}: {e}", lock_path.display()));
    lock.lock().unwrap_or_else(|e| panic!("locking {}: {e}", lock_path.display()));
    if python.is_file() && std::fs::read_to_string(&stamp).is_ok_and(|s| s == text) {
        return python;
    }
    let _ = std::fs::remove_dir_all(&dir);
    let run = |cmd: &mut Command, what: &str| {
        let o = cmd.output().unwrap_or_else(|e| panic!("{what}: cannot run it: {e}"));
        assert!(
            o.status.success(),
            "{what} failed ({}):\n{}{}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    };
    run(
        Command::new("python3").arg("-m").arg("venv").arg(&dir),
        &format!("python3 -m venv target/{env} (on Debian or Ubuntu, `apt install python3-venv`)"),
    );
    run(
        Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r"])
            .arg(&requirements_path),
        &format!("installing tests/python/{requirements} into target/{env}"),
    );
    std::fs::write(&stamp, text).unwrap_or_else(|e| panic!("writing {}: {e}", stamp.display()));
    python
}

/// Whether the pose (x, y, θ) is one of `samples` (x, y, θ), to 1e-9 m and rad (θ compared
/// modulo a turn): a recorded pose that must be exactly one of a robot's odometry samples, mapped.
#[must_use]
pub fn pose_is_one_of(x: f64, y: f64, theta: f64, samples: &[(f64, f64, f64)]) -> bool {
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    samples.iter().any(|m| (m.0 - x).abs() < 1e-9 && (m.1 - y).abs() < 1e-9 && wrap(m.2 - theta).abs() < 1e-9)
}

/// Serialises the tests that run whole swarms: on a 2-core machine, several swarms at once would
/// measure the scheduler rather than the swarm. Hold the guard for the whole test.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A child process that is killed and reaped when dropped, even when the test panics.
#[derive(Debug)]
pub struct Reaped(pub Child);

impl Reaped {
    /// Start `bin(name)` with `args`, output to `log` (or discarded).
    pub fn spawn(name: &str, args: &[&str], log: Option<&Path>) -> Self {
        Self::spawn_with_env(name, args, &[], log)
    }

    /// [`Reaped::spawn`] with extra environment variables (e.g. `RUST_LOG`).
    pub fn spawn_with_env(name: &str, args: &[&str], env: &[(&str, &str)], log: Option<&Path>) -> Self {
        Self::spawn_program(bin(name), args, env, log)
    }

    /// Start any `program` (a path, or a name looked up in `PATH`) with `args`.
    pub fn spawn_program(
        program: impl AsRef<std::ffi::OsStr>,
        args: &[&str],
        env: &[(&str, &str)],
        log: Option<&Path>,
    ) -> Self {
        let program = program.as_ref();
        let mut cmd = Command::new(program);
        cmd.args(args).envs(env.iter().copied()).stdin(Stdio::null());
        match log {
            Some(p) => {
                let f = std::fs::File::create(p).unwrap();
                cmd.stdout(f.try_clone().unwrap()).stderr(f);
            }
            None => {
                cmd.stdout(Stdio::null()).stderr(Stdio::null());
            }
        }
        Self(cmd.spawn().unwrap_or_else(|e| panic!("starting {}: {e}", program.display())))
    }

    #[must_use]
    pub fn pid(&self) -> u32 {
        self.0.id()
    }

    /// Wait up to `timeout` for the process to exit.
    pub fn wait_for(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return Some(s);
            }
            if Instant::now() > end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Send a signal by name (`TERM`, `KILL`, …) with the system's `kill`.
    pub fn signal(&self, sig: &str) {
        signal(self.pid(), sig);
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Send `sig` to `pid`.
pub fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill").arg(format!("-{sig}")).arg(pid.to_string()).status().unwrap().success();
    assert!(ok, "kill -{sig} {pid} failed");
}

/// Whether `pid` is a running (not zombie) process.
#[must_use]
pub fn running(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the parenthesised command name.
        Ok(stat) => {
            stat.rsplit(')').next().and_then(|r| r.split_whitespace().next()).is_some_and(|s| s != "Z" && s != "X")
        }
        Err(_) => false,
    }
}

/// Children of `pid` with their command lines.
#[must_use]
pub fn children(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(child) = entry.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{child}/stat")) else { continue };
        let ppid =
            stat.rsplit(')').next().and_then(|r| r.split_whitespace().nth(1)).and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(pid) && running(child) {
            let cmdline = std::fs::read(format!("/proc/{child}/cmdline")).unwrap_or_default();
            let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
            out.push((child, cmdline));
        }
    }
    out.sort();
    out
}

/// Poll `f` every 20 ms until it returns true or `timeout` passes; returns the last result.
pub fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    loop {
        if f() {
            return true;
        }
        if Instant::now() > end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A free TCP port on 127.0.0.1.
#[must_use]
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Run `stmr sim` into `out` with `args` and panic on failure.
pub fn sim(args: &[&str], out: &Path) {
    let o = Command::new(bin("stmr")).arg("sim").args(args).arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "stmr sim {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
}

/// Assert two run directories have byte-identical trajectories and metrics.
pub fn assert_same_run(a: &Path, b: &Path) {
    for file in ["trajectories.csv", "metrics.csv"] {
        let (x, y) = (std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap());
        assert!(x.len() > 100, "{} is nearly empty", a.join(file).display());
        if x != y {
            let line = x.split(|&c| c == b'\n').zip(y.split(|&c| c == b'\n')).position(|(p, q)| p != q);
            panic!(
                "{file} differs between {} and {} (first at line {:?})",
                a.display(),
                b.display(),
                line.map(|l| l + 1)
            );
        }
    }
}

/// Rows of a CSV file (its header skipped) as f64 columns; a field that is not a number is NaN,
/// a missing file no rows.
#[must_use]
pub fn csv_rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|f| f.parse().unwrap_or(f64::NAN)).collect())
        .collect()
}

/// The JSON of `dir/summary.json`.
#[must_use]
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

/// Debian's headless Chromium for the web view's tests: found on `PATH`, or installed with apt
/// (`chromium`, as root, or through `sudo -n`) the first time, under a lock. Returns its path.
///
/// # Panics
/// When it is not installed and cannot be (no apt, no root), saying what to install.
#[must_use]
pub fn chromium() -> PathBuf {
    let lock_path = target_dir().join("chromium.lock");
    let lock = std::fs::File::create(&lock_path).unwrap_or_else(|e| panic!("creating {}: {e}", lock_path.display()));
    lock.lock().unwrap_or_else(|e| panic!("locking {}: {e}", lock_path.display()));
    let find = || {
        ["chromium", "chromium-browser"].iter().find_map(|name| {
            std::env::var_os("PATH")
                .and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(name)).find(|p| p.is_file()))
        })
    };
    if let Some(p) = find() {
        return p;
    }
    let root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let apt = |args: &[&str]| {
        let mut c = if root { Command::new("apt-get") } else { Command::new("sudo") };
        if !root {
            c.args(["-n", "apt-get"]);
        }
        c.args(args).env("DEBIAN_FRONTEND", "noninteractive").output()
    };
    let install = ["install", "-y", "--no-install-recommends", "chromium"];
    let ok = |o: std::io::Result<std::process::Output>| o.is_ok_and(|o| o.status.success());
    // A fresh machine may have no package lists yet.
    if !ok(apt(&install)) {
        let _ = apt(&["update"]);
        let o = apt(&install);
        assert!(
            o.as_ref().is_ok_and(|o| o.status.success()),
            "the web view's tests drive Debian's chromium headless and could not install it \
             (apt-get install chromium, as root): {:?}",
            o.map(|o| String::from_utf8_lossy(&o.stderr).into_owned())
        );
    }
    find().expect("chromium installed but not on PATH")
}
