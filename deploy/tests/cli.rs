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
    for d in ["runs/turtlebot-5-1", "runs/turtlebot-5-1-2", "runs/turtlebot-5-1-3"] {
        assert!(tmp.path().join(d).join("summary.json").is_file(), "{d}");
    }
    // With --out: refused when it holds a run, replaced (no stale files left) with --force.
    let out = tmp.path().join("mine");
    assert!(run(&["--out", out.to_str().unwrap()]).status.success());
    std::fs::write(out.join("stale.txt"), "from before").unwrap();
    let o = run(&["--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("stale.txt").is_file(), "a refused run touched nothing");
    assert!(run(&["--out", out.to_str().unwrap(), "--force"]).status.success());
    assert!(!out.join("stale.txt").exists() && out.join("summary.json").is_file());
}
