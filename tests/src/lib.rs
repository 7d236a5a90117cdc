//! Helpers for the end-to-end tests in `tests/`: locating the workspace's real binaries.
//!
//! `cargo test --workspace` builds every binary before it runs any test (the `stmr-deploy`
//! package has integration tests, which makes cargo build its `stmr` binary).

use std::path::PathBuf;

/// Path of a workspace binary, next to the running test executable (`target/<profile>/`).
///
/// # Panics
/// When the binary has not been built (run `cargo test --workspace`, or `cargo build` first).
#[must_use]
#[allow(clippy::expect_used, clippy::panic)] // test support: a missing binary is a test failure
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
