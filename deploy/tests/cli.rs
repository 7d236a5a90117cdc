//! The `stmr` command line: built-in scenarios, overrides and their errors.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::process::Command;

fn stmr(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stmr")).args(args).output().unwrap()
}

#[test]
fn lists_the_builtin_scenarios() {
    let o = stmr(&["scenarios"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    for name in ["default", "paper-sim-20", "paper-sim-20-nodwell", "connectivity-50", "turtlebot-5"] {
        assert!(out.lines().any(|l| l.starts_with(name)), "{name} missing from {out}");
    }
}

#[test]
fn unknown_scenarios_and_bad_overrides_fail_with_a_message() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let out = out.to_str().unwrap();
    let o = stmr(&["sim", "no-such-scenario", "--out", out]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("built-in: default, paper-sim-20"));
    let o = stmr(&["sim", "turtlebot-5", "--set", "dwell.na=-1", "--out", out]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--set: field `dwell.na`"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = stmr(&["sim", "turtlebot-5", "--set", "agents=3", "--set", "duration=1", "--json", "--out", out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((s["n"].as_u64(), s["ticks"].as_u64()), (Some(3), Some(20)));
}

#[test]
fn runs_never_write_over_each_other() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_stmr"))
            .current_dir(tmp.path())
            .args(["sim", "turtlebot-5", "--set", "duration=0.5", "--no-report"])
            .args(args)
            .output()
            .unwrap()
    };
    // Without --out: a fresh directory per run.
    for _ in 0..3 {
        assert!(run(&[]).status.success());
    }
    for d in ["runs/turtlebot-5-1", "runs/turtlebot-5-1-run2", "runs/turtlebot-5-1-run3"] {
        assert!(tmp.path().join(d).join("summary.json").is_file(), "{d}");
    }
    // With --out: refused when it holds a run, replaced with --force.
    let out = tmp.path().join("mine");
    assert!(run(&["--out", out.to_str().unwrap()]).status.success());
    let o = run(&["--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(run(&["--out", out.to_str().unwrap(), "--force"]).status.success());
    assert!(out.join("summary.json").is_file());
    // A file that is not a run's is never removed, even with --force, and is named.
    std::fs::write(out.join("stale.txt"), "from before").unwrap();
    for force in [&[][..], &["--force"]] {
        let o = run(&[&["--out", out.to_str().unwrap()][..], force].concat());
        assert!(!o.status.success());
        assert!(String::from_utf8_lossy(&o.stderr).contains("stale.txt"), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(std::fs::read_to_string(out.join("stale.txt")).unwrap(), "from before");
        assert!(out.join("summary.json").is_file(), "a refused run touched nothing");
    }
}

/// A user's directory with files of their own, and the run it must never lose.
fn users_files(dir: &std::path::Path) -> Vec<(std::path::PathBuf, &'static str)> {
    let files = [
        (dir.join("notes.txt"), "my notes"),
        (dir.join("sub/thesis.tex"), "\\documentclass{article}"),
        (dir.join("keepdir/data.csv"), "a,b\n1,2\n"),
    ];
    for (p, text) in &files {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    files.to_vec()
}

fn assert_untouched(files: &[(std::path::PathBuf, &str)]) {
    for (p, text) in files {
        assert_eq!(std::fs::read_to_string(p).unwrap(), *text, "{} was changed", p.display());
    }
}

#[test]
fn force_never_removes_what_is_not_a_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("thesis");
    let files = users_files(&dir);
    for cmd in ["sim", "up"] {
        for force in [false, true] {
            let mut args = vec![cmd, "default", "--set", "duration=1", "--out", dir.to_str().unwrap()];
            if force {
                args.push("--force");
            }
            let o = stmr(&args);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{args:?}: {err}");
            for name in ["notes.txt", "sub/", "keepdir/"] {
                assert!(err.contains(name), "{args:?} does not name {name}: {err}");
            }
            assert_untouched(&files);
            assert!(!dir.join("run.log").exists() && !dir.join("scenario.toml").exists(), "{args:?} wrote into it");
        }
    }
    // Its own run directory there (`.` is the directory the user is in) is not cleared either.
    let here = tmp.path().join("here");
    std::fs::create_dir(&here).unwrap();
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_stmr")).current_dir(&here).args(args).output().unwrap();
    let o = run(&["sim", "default", "--set", "duration=1", "--no-report", "--out", "."]);
    assert!(o.status.success(), "an empty working directory may hold a run: {}", String::from_utf8_lossy(&o.stderr));
    for cmd in ["sim", "up"] {
        let o = run(&[cmd, "default", "--set", "duration=1", "--out", ".", "--force"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("will not clear") && err.contains("working directory"), "{err}");
        let o = run(&[cmd, "default", "--set", "duration=1", "--out", "..", "--force"]);
        assert!(!o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(here.join("summary.json").is_file());
    }
    // Nor the home directory, nor the root.
    let home = tmp.path().join("home");
    std::fs::create_dir(&home).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_stmr"))
        .current_dir(&here)
        .env("HOME", &home)
        .args(["sim", "default", "--set", "duration=1", "--no-report", "--out"])
        .arg(&home)
        .output()
        .unwrap();
    assert!(o.status.success());
    let o = Command::new(env!("CARGO_BIN_EXE_stmr"))
        .current_dir(&here)
        .env("HOME", &home)
        .args(["sim", "default", "--set", "duration=1", "--force", "--out"])
        .arg(&home)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("home directory"), "{err}");
    assert!(home.join("summary.json").is_file());
    let o = stmr(&["sim", "default", "--set", "duration=1", "--force", "--out", "/"]);
    assert!(!o.status.success());
}

#[test]
fn every_command_that_writes_a_directory_follows_one_rule() {
    let tmp = tempfile::tempdir().unwrap();
    let fleet = concat!(env!("CARGO_MANIFEST_DIR"), "/fleets/turtlebot-5.toml");
    let run = tmp.path().join("run");
    assert!(
        stmr(&["sim", "default", "--set", "duration=1", "--no-report", "--out", run.to_str().unwrap()])
            .status
            .success()
    );
    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("deploy", vec!["deploy", "render", fleet, "--out"]),
        ("deploy-open", vec!["deploy", "render", fleet, "--insecure", "--out"]),
        (
            "sweep",
            vec![
                "sweep",
                "default",
                "--grid",
                "agents=2,3",
                "--seeds",
                "1",
                "--seconds",
                "0.5",
                "--keep-runs",
                "--out",
            ],
        ),
    ];
    for (name, args) in &cases {
        let out = tmp.path().join(name);
        let with = |extra: &[&str]| {
            let mut a: Vec<&str> = args.clone();
            a.push(out.to_str().unwrap());
            a.extend(extra);
            stmr(&a)
        };
        let o = with(&[]);
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let written = tree(&out);
        if *name == "sweep" {
            // The same sweep again resumes; another needs --force.
            assert!(with(&[]).status.success());
            let o = stmr(&[
                "sweep",
                "default",
                "--grid",
                "agents=4",
                "--seeds",
                "1",
                "--seconds",
                "0.5",
                "--out",
                out.to_str().unwrap(),
            ]);
            assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--force"));
        } else {
            let o = with(&[]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success() && err.contains("--force"), "{name} replaced its output silently: {err}");
            let o = with(&["--force"]);
            assert!(
                o.status.success(),
                "{name} --force: everything it wrote is its own: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert_eq!(tree(&out), written, "{name}");
        }
        let files = users_files(&out);
        let o = if *name == "sweep" {
            stmr(&[
                "sweep",
                "default",
                "--grid",
                "agents=4",
                "--seeds",
                "1",
                "--seconds",
                "0.5",
                "--force",
                "--out",
                out.to_str().unwrap(),
            ])
        } else {
            with(&["--force"])
        };
        assert!(!o.status.success(), "{name}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("notes.txt"),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_untouched(&files);
    }
    // A re-render keeps the site CA: the certificates installed on the robots stay valid.
    let ca = std::fs::read(tmp.path().join("deploy/ca/ca-key.pem")).unwrap();
    let again = tmp.path().join("deploy2");
    assert!(stmr(&["deploy", "render", fleet, "--out", again.to_str().unwrap()]).status.success());
    std::fs::copy(tmp.path().join("deploy/ca/ca.pem"), again.join("ca/ca.pem")).unwrap();
    std::fs::copy(tmp.path().join("deploy/ca/ca-key.pem"), again.join("ca/ca-key.pem")).unwrap();
    assert!(stmr(&["deploy", "render", fleet, "--force", "--out", again.to_str().unwrap()]).status.success());
    assert_eq!(std::fs::read(again.join("ca/ca-key.pem")).unwrap(), ca);
}

/// Every file under `dir`, relative, sorted.
fn tree(dir: &std::path::Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                stack.push(e.path());
            } else {
                out.push(e.path().strip_prefix(dir).unwrap().display().to_string());
            }
        }
    }
    out.sort();
    out
}
