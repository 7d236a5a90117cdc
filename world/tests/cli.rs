//! The `stmr-world` command line (this test also makes `cargo test` build the binary for the
//! end-to-end tests).
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::process::Command;

#[test]
fn a_bad_scenario_file_is_rejected_before_any_network_is_touched() {
    let dir = std::env::temp_dir().join(format!("stmr-world-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, "name = \"x\"\nagents = 3\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n[render]\npixels = 2\n")
        .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_stmr-world"))
        .arg("--scenario")
        .arg(&path)
        .args(["--connect", "tcp/127.0.0.1:1"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&format!("{}:7: field `render.pixels`", path.display())), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
