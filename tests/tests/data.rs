//! docs/data.md's pandas snippet, run against a real run, so the documented columns and the
//! code that reads them cannot drift apart.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::process::Command;

use stmr_tests::{python, sim};

/// The first ```python block of docs/data.md.
fn snippet() -> String {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/data.md")).unwrap();
    let start = doc.find("```python\n").expect("docs/data.md has a python block") + "```python\n".len();
    let len = doc[start..].find("```").unwrap();
    doc[start..start + len].to_owned()
}

#[test]
fn the_documented_pandas_snippet_loads_a_run_and_plots_its_polarisation() {
    let interpreter = python();
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    sim(&["default", "--set", "duration=5", "--seed", "2"], &run);
    let script = tmp.path().join("snippet.py");
    std::fs::write(&script, snippet()).unwrap();
    let o = Command::new(interpreter).arg(&script).arg(&run).output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "the snippet failed:\n{out}{err}");
    // default: 20 agents, 5 s of 0.05 s steps (ticks 0..=100).
    assert!(out.contains("20 agents, 101 ticks"), "{out}");
    let png = std::fs::read(run.join("polarisation.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}
