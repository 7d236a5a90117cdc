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
        // In lockstep each agent process wakes at least once per tick, for that tick's frame.
        if mode == "lockstep" {
            assert!(s["agent_switches_per_agent_tick"].as_f64().unwrap() >= 1.0, "{mode}: {s}");
        }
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
