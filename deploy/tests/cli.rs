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
