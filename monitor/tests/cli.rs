//! The `stmr-monitor` command line (this test also makes `cargo test` build the binary for the
//! end-to-end tests).
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::process::Command;

#[test]
fn rejects_a_bad_swarm_name() {
    let o = Command::new(env!("CARGO_BIN_EXE_stmr-monitor"))
        .args(["--swarm", "no/slashes", "--connect", "tcp/127.0.0.1:1"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("swarm name"), "{}", String::from_utf8_lossy(&o.stderr));
}
