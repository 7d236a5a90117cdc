//! `stmr bench` measures what it says: the steady-state CPU and context switches of every
//! process of a run, per agent-tick, and the Zenoh floors it compares them with.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use stmr_tests::serial;

#[test]
fn bench_reports_steady_state_usage_of_every_process_and_the_floors() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let o = std::process::Command::new(stmr_tests::bin("stmr"))
        .args(["bench", "--lockstep", "3", "--realtime", "2", "--seconds", "3", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["topology"], "world");
    // Everything the bench wrote is recognised as its own: `--force` may replace all of it.
    let e = stmr_rundir::output::claim(&out, stmr_rundir::output::Layout::bench(), false).unwrap_err();
    assert!(matches!(e, stmr_rundir::output::OutputError::Taken(..)), "{e}");
    // Each floor: round-trip times in order, and an echo process that did spend CPU answering.
    for name in ["to_router", "to_router_paced", "via_router"] {
        let f = &report["floors"][name];
        let (p50, p99) = (f["p50_ms"].as_f64().unwrap(), f["p99_ms"].as_f64().unwrap());
        assert!(p50 > 0.0 && p99 >= p50, "{name}: {f}");
        let cpu = f["echo_cpu_per_round_trip_us"].as_f64().unwrap();
        assert!(cpu > 0.0 && cpu.is_finite(), "{name}: {f}");
        assert!(f["echo_switches_per_round_trip"].as_f64().unwrap() > 0.0, "{name}: {f}");
    }
    assert_eq!(report["floors"]["to_router_paced"]["gap_ms"], 50.0);
    for (mode, agents) in [("lockstep", 3u64), ("realtime", 2)] {
        let row = &report[mode][0];
        assert_eq!(row["agents"], agents);
        let s = &row["steady"];
        let (from, to) = (s["from_tick"].as_u64().unwrap(), s["to_tick"].as_u64().unwrap());
        // The window leaves out start-up and shut-down: 20 % to 90 % of 60 ticks.
        assert!((12..=20).contains(&from) && (54..=60).contains(&to), "{mode}: {s}");
        assert_eq!(s["agent_ticks"].as_u64().unwrap(), agents * (to - from), "{mode}: {s}");
        let by = &s["by_process"];
        assert_eq!(by["stmr-agent"]["processes"].as_u64(), Some(agents), "{mode}: {by}");
        for p in ["stmr-world", "stmr-monitor", "launcher"] {
            assert_eq!(by[p]["processes"].as_u64(), Some(1), "{mode}: {p}: {by}");
        }
        // The totals are the groups' sums, over the window's agent-ticks.
        let groups: f64 = by.as_object().unwrap().values().map(|g| g["cpu_s"].as_f64().unwrap()).sum();
        let all = s["cpu_per_agent_tick_us"].as_f64().unwrap();
        assert!(all > 0.0, "{mode}: {s}");
        let want = groups * 1e6 / s["agent_ticks"].as_f64().unwrap();
        assert!((all - want).abs() <= 1e-6 * want, "{mode}: {all} vs {want}");
        // The agents' switches per agent-tick are their group's switches over the window's
        // agent-ticks. (Not at least one per tick: an agent still busy with its tick when the
        // next frame arrives reads it without ever waiting, which a loaded 2-core machine shows.)
        let agent = &by["stmr-agent"];
        let switches = agent["voluntary_switches"].as_f64().unwrap() + agent["involuntary_switches"].as_f64().unwrap();
        let per = s["agent_switches_per_agent_tick"].as_f64().unwrap();
        assert!(switches > 0.0, "{mode}: {s}");
        assert!((per - switches / s["agent_ticks"].as_f64().unwrap()).abs() <= 1e-9, "{mode}: {s}");
    }
    let rt = &report["realtime"][0];
    // Resident memory counts the shared pages of the executable in full, the proportional set
    // size its share only, and the anonymous memory none of them.
    let (rss, pss, anon) = (
        rt["agent_rss_mean_mib"].as_f64().unwrap(),
        rt["agent_pss_mean_mib"].as_f64().unwrap(),
        rt["agent_anon_mean_mib"].as_f64().unwrap(),
    );
    assert!(rss > 1.0 && pss > 0.0 && anon > 0.0, "{rt}");
    assert!(anon <= pss && pss <= rss, "{rt}");
    assert!(out.join("bench.json").is_file());
}

#[test]
fn the_scale_benchmark_measures_each_case_in_its_own_process_at_the_scenarios_density() {
    // Alone: its cases load both cores, and the other benches' figures are of a machine at rest.
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scale");
    let o = std::process::Command::new(stmr_tests::bin("stmr"))
        .args(["bench", "--scale", "--scale-agents", "20,80", "--scale-models", "point,disc", "--seconds", "0.5"])
        .args(["--threads", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scale.json")).unwrap()).unwrap();
    let cases = report["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4, "{stdout}");
    for c in cases {
        let (n, side) = (c["agents"].as_f64().unwrap(), c["side"].as_f64().unwrap());
        // `default` is 20 agents in a 3 m square: the density is kept.
        assert!((n / (side * side) - 20.0 / 9.0).abs() < 1e-9, "{c}");
        assert_eq!(c["ticks"], 10, "{c}");
        // Below 64 agents one thread, from there the ones asked for.
        assert_eq!(c["threads"].as_u64().unwrap(), if n < 64.0 { 1 } else { 2 }, "{c}");
        let (wall, per_tick, rt) =
            (c["wall_s"].as_f64().unwrap(), c["ms_per_tick"].as_f64().unwrap(), c["realtime"].as_f64().unwrap());
        assert!((per_tick - wall * 1e3 / 11.0).abs() < 1e-9 && (rt - 0.5 / wall).abs() < 1e-9, "{c}");
        assert!(c["peak_mib"].as_f64().unwrap() > 1.0, "{c}");
        assert!(c["record_ms_max"].as_f64().unwrap() >= c["record_ms_mean"].as_f64().unwrap(), "{c}");
    }
    // The run directories are scratch: removed after each case.
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().starts_with("scale-")));
    for f in ["scale.csv", "scale.png", "scale.svg"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert_eq!(std::fs::read_to_string(out.join("scale.csv")).unwrap().lines().count(), 5);
    // No exponent is fitted from fewer than two cases of N ≥ 100.
    assert!(!stdout.contains("grows as"), "{stdout}");
}

#[test]
fn the_process_bench_runs_whole_and_near_frames_and_checks_each_against_stmr_sim() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("processes");
    let port = stmr_tests::free_port().to_string();
    let o = std::process::Command::new(stmr_tests::bin("stmr"))
        .args(["bench", "--processes", "30", "--processes-range", "1", "--seconds", "6", "--port", &port, "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("processes.json")).unwrap()).unwrap();
    let cases = report["cases"].as_array().unwrap();
    let frames: Vec<&str> = cases.iter().map(|c| c["frames"].as_str().unwrap()).collect();
    assert_eq!(frames, ["full", "near"], "{stdout}");
    let f = |c: &serde_json::Value, k: &str| c[k].as_f64().unwrap_or(f64::NAN);
    for c in cases {
        assert_eq!(c["identical_to_sim"], true, "{c}");
        let (n, side) = (f(c, "agents"), f(c, "side_m"));
        assert!((n / (side * side) - 20.0 / 9.0).abs() < 1e-9, "the density is kept: {c}");
        assert!(f(c, "startup_s") > 0.0 && f(c, "speedup") > 0.0, "{c}");
        assert!(f(c, "pss_total_mib") > 0.0 && f(c, "pss_total_mib") <= f(c, "rss_total_mib"), "{c}");
        assert_eq!(c["memory"]["stmr-agent"]["processes"], 30, "{c}");
    }
    let (full, near) = (&cases[0], &cases[1]);
    // The whole frame holds all 30; a 1 m range at 2.2 agents per m² about 8. (The bytes the
    // agents received are measured between the launcher's marks, which it takes when it hears the
    // clock, late when it is starved: not asserted here.)
    assert!((f(full, "poses_per_frame") - 30.0).abs() < 1e-9, "{full}");
    assert!(f(near, "poses_per_frame") < 15.0, "{near}");
}
