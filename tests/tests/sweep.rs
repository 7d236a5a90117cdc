//! `stmr sweep`: a sweep's run is `stmr sim`'s run of the same point and seed byte for byte;
//! an interrupted sweep resumes to the results of an uninterrupted one; bad grids and values
//! are refused before anything runs, naming what is wrong.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use stmr_tests::{Reaped, assert_same_run, bin, sim, wait_until};

fn sweep(args: &[&str], out: &Path) -> std::process::Output {
    Command::new(bin("stmr")).arg("sweep").args(args).arg("--out").arg(out).output().unwrap()
}

/// runs.csv without its wall-time column (the one value that differs between two sweeps).
fn results(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_owned()).collect()
}

#[test]
fn a_sweeps_run_is_stmr_sims_run_of_the_same_point_and_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let args = ["paper-sim-20", "--grid", "controller.gain=0.05,0.2", "--grid", "speed=0.08:0.12:2", "--seeds", "2-3"];
    let o = sweep(&[&args[..], &["--seconds", "3", "--keep-runs"]].concat(), &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Point 2 is gain 0.2, speed 0.08 (the first axis varies slowest).
    let alone = tmp.path().join("alone");
    sim(
        &[
            "paper-sim-20",
            "--seed",
            "3",
            "--set",
            "controller.gain=0.2",
            "--set",
            "speed=0.08",
            "--set",
            "duration=3",
            "--no-report",
        ],
        &alone,
    );
    assert_same_run(&out.join("runs/p2-s3"), &alone);
    // The tables: one row per run, one per point, with the grid values.
    let runs = results(&out);
    assert_eq!(runs.len(), 1 + 4 * 2, "{runs:?}");
    assert!(runs[0].starts_with("point,controller.gain,speed,seed,final_polarisation"), "{}", runs[0]);
    assert!(runs[6].starts_with("2,0.2,0.08,3,"), "{runs:?}");
    let points = std::fs::read_to_string(out.join("points.csv")).unwrap();
    assert_eq!(points.lines().count(), 1 + 4);
    assert!(points.lines().nth(3).unwrap().starts_with("2,0.2,0.08,2,"), "{points}");
    // Its final polarisation is the run's own (summary.json of the kept run).
    let sum: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("runs/p2-s3/summary.json")).unwrap()).unwrap();
    let pol: f64 = runs[6].split(',').nth(4).unwrap().parse().unwrap();
    assert_eq!(pol, sum["final_metrics"]["polarisation"].as_f64().unwrap());
    for f in ["summary.md", "runs.json", "plots/late_polarisation.png", "plots/cohesion.svg"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // Everything the sweep wrote is recognised as its own: `--force` may replace all of it.
    let e = stmr_rundir::output::claim(&out, stmr_rundir::output::Layout::sweep(), false).unwrap_err();
    assert!(matches!(e, stmr_rundir::output::OutputError::Taken(..)), "{e}");
}

#[test]
fn a_sweep_over_the_perception_model_runs_the_camera_as_stmr_sim_does() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let args = ["turtlebot-5", "--grid", "render.flow=physical,image", "--grid", "camera.pixels=90,640"];
    let o = sweep(&[&args[..], &["--seeds", "1", "--seconds", "2", "--keep-runs"]].concat(), &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Point 3 is the camera at 640 pixels.
    let alone = tmp.path().join("alone");
    let set = ["--set", "render.flow=image", "--set", "camera.pixels=640", "--set", "duration=2", "--no-report"];
    sim(&[&["turtlebot-5", "--seed", "1"][..], &set[..]].concat(), &alone);
    assert_same_run(&out.join("runs/p3-s1"), &alone);
    // The analytic points do not use the camera, so its pixels change nothing there; the
    // camera's do.
    let runs = results(&out);
    let tail = |row: &str| row.split(',').skip(4).collect::<Vec<_>>().join(",");
    assert_eq!(tail(&runs[1]), tail(&runs[2]), "{runs:?}");
    assert_ne!(tail(&runs[3]), tail(&runs[4]), "{runs:?}");
}

#[test]
fn an_interrupted_sweep_resumes_to_the_results_of_an_uninterrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    let args =
        ["paper-sim-20", "--grid", "controller.gain=log:0.01:1:5", "--seeds", "1-8", "--seconds", "4", "--jobs", "1"];
    let whole = tmp.path().join("whole");
    let o = sweep(&args, &whole);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let cut = tmp.path().join("cut");
    let mut a: Vec<&str> = args.to_vec();
    a.extend(["--out", cut.to_str().unwrap()]);
    a.insert(0, "sweep");
    let log = tmp.path().join("sweep.log");
    let mut first = Reaped::spawn("stmr", &a, Some(&log));
    let lines = || std::fs::read_to_string(cut.join("done.jsonl")).map(|t| t.lines().count()).unwrap_or(0);
    assert!(wait_until(Duration::from_secs(120), || lines() >= 3), "no runs finished");
    first.signal("INT");
    let status = first.wait_for(Duration::from_secs(60)).expect("the sweep did not stop on Ctrl-C");
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(status.code(), Some(130), "{text}");
    let kept = lines();
    assert!(kept < 40, "it ran to the end ({kept} runs) instead of stopping");
    assert!(text.contains("run the same command again to resume"), "{text}");
    assert!(!cut.join("runs.csv").exists(), "results of an unfinished sweep");

    let o = sweep(&args, &cut);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&format!("resuming: {kept} of 40 runs already done")), "{err}");
    assert_eq!(results(&cut), results(&whole));
    assert_eq!(std::fs::read_to_string(cut.join("done.jsonl")).unwrap().lines().count(), 40, "a run was done twice");

    // Another sweep into the same directory is refused, unless --force.
    let other = ["paper-sim-20", "--grid", "controller.gain=0.1,0.2", "--seeds", "1", "--seconds", "1"];
    let o = sweep(&other, &cut);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("holds another sweep"));
    let o = sweep(&[&other[..], &["--force"]].concat(), &cut);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(results(&cut).len(), 1 + 2);
}

#[test]
fn bad_grids_and_values_are_refused_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, words) in [
        (vec!["--grid", "controller.gain=0.1:0.5"], "--grid controller.gain=0.1:0.5: a linear range is FROM:TO:COUNT"),
        (vec!["--grid", "agents=5,five"], "grid point 1 (agents=five)"),
        (vec!["--grid", "speed=0.1,-1"], "grid point 1 (speed=-1)"),
        (vec!["--grid", "nope=1,2"], "grid point 0 (nope=1)"),
        (vec!["--grid", "speed=0.1,0.2", "--grid", "speed=0.3,0.4"], "given by two --grid"),
        (vec!["--grid", "speed=0.1,0.2", "--set", "speed=0.3"], "also fixed by --set"),
        (vec!["--grid", "speed=0.1,0.2", "--seeds", "5-1"], "--seeds 5-1"),
    ] {
        let out = tmp.path().join("x");
        let mut a = vec!["paper-sim-20"];
        a.extend(args.iter().copied());
        let o = sweep(&a, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{a:?} was accepted");
        assert!(err.contains(words), "{a:?}: {err}");
        assert!(!out.join("done.jsonl").exists(), "{a:?} ran something");
    }
}
