//! `stmr paper --quick` end to end: every figure and the claims table are written, the claims'
//! numbers agree with what is recomputed here, independently, from the run directories the suite
//! leaves behind, the dwell bound (an invariant of the gate) is reproduced, and a second run gives
//! a byte-identical claims table.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use serde_json::Value;
use stmr_tests::bin;

fn paper(out: &Path) -> String {
    let o = Command::new(bin("stmr")).args(["paper", "--quick", "--out"]).arg(out).output().unwrap();
    assert!(o.status.success(), "stmr paper failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Last tick's (x, y, theta) of every agent, from `trajectories.csv`.
fn final_poses(dir: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let rows: Vec<Vec<String>> = text.lines().skip(1).map(|l| l.split(',').map(str::to_owned).collect()).collect();
    let last = rows.last().unwrap()[0].clone();
    rows.iter()
        .filter(|r| r[0] == last)
        .map(|r| (r[3].parse().unwrap(), r[4].parse().unwrap(), r[5].parse().unwrap()))
        .collect()
}

/// Every agent's target column over time, from `trajectories.csv`.
fn signals(dir: &Path) -> (Vec<Vec<Option<u32>>>, f64) {
    let text = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let mut by_agent: BTreeMap<u32, Vec<Option<u32>>> = BTreeMap::new();
    let mut dt = 0.0;
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        if f[0] == "1" {
            dt = f[1].parse().unwrap();
        }
        by_agent.entry(f[2].parse().unwrap()).or_default().push((!f[8].is_empty()).then(|| f[8].parse().unwrap()));
    }
    (by_agent.into_values().collect(), dt)
}

fn last_metric(dir: &Path, column: &str) -> f64 {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == column).unwrap();
    text.lines().last().unwrap().split(',').nth(i).unwrap().parse().unwrap()
}

fn claim<'a>(table: &'a Value, id: &str) -> &'a Value {
    table["claims"].as_array().unwrap().iter().find(|c| c["id"] == id).unwrap_or_else(|| panic!("no claim {id}"))
}

#[test]
fn the_quick_paper_suite_writes_every_figure_and_a_claims_table_that_agrees_with_its_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("a");
    let stdout = paper(&out);
    // Everything the suite wrote is recognised as its own: `--force` may replace all of it.
    let e = stmr_rundir::output::claim(&out, stmr_rundir::output::Layout::paper(), false).unwrap_err();
    assert!(matches!(e, stmr_rundir::output::OutputError::Taken(..)), "{e}");
    assert!(stdout.contains("claims reproduced"), "{stdout}");

    // Every figure, as PNG and SVG, and referenced by paper.md.
    let page = std::fs::read_to_string(out.join("paper.md")).unwrap();
    for stem in [
        "sim1a-trajectories",
        "sim1b-headings",
        "sim1c-trajectories-nodwell",
        "simexp2-switching",
        "comp_a-single-controlled",
        "compare-all-controlled",
        "connectivity-lambda2",
        "connectivity-lambda2-feedback",
        "connectivity2-headings",
        "turtlebot-trials",
        "turtlebot-camera-trials",
        "camera-flow",
    ] {
        let png = std::fs::read(out.join("figures").join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
        let svg = std::fs::read_to_string(out.join("figures").join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{stem}.svg");
        assert!(page.contains(&format!("figures/{stem}.png")), "paper.md lacks {stem}");
    }

    // The table: complete, consistent, every claim the issue names is there.
    let table: Value = serde_json::from_str(&std::fs::read_to_string(out.join("claims.json")).unwrap()).unwrap();
    let claims = table["claims"].as_array().unwrap();
    assert_eq!(table["quick"], true);
    // Each claim counts once, under its current criterion: a revised one is kept (with its
    // verdict) but counted by the as-written criterion that replaces it, right below it.
    let current: Vec<&Value> = claims.iter().filter(|c| c["revised"].is_null()).collect();
    assert_eq!(table["total"].as_u64().unwrap() as usize, current.len());
    // 36 claims, the 7 about the interaction graphs once more under the feedback weighting, the
    // 5 about the Turtlebots once more on the trials with camera perception, and the 8 of the
    // sim1 runs once more with the flow of Eq. 2 as printed.
    assert_eq!(current.len(), 36 + 7 + 5 + 8, "the paper's claims");
    let reproduced = current.iter().filter(|c| c["reproduced"] == true).count();
    assert_eq!(table["reproduced"].as_u64().unwrap() as usize, reproduced);
    let first = claims.iter().filter(|c| c["replaces"].is_null()).filter(|c| c["reproduced"] == true).count();
    assert_eq!(table["reproduced_first_criteria"].as_u64().unwrap() as usize, first);
    let md = std::fs::read_to_string(out.join("claims.md")).unwrap();
    assert!(md.contains(&format!("{reproduced} of {} claims reproduced", current.len())));
    let rows = md.lines().filter(|l| ["| ✅", "| ❌", "| ≈"].iter().any(|m| l.starts_with(m))).count();
    assert_eq!(rows, claims.len(), "one row per criterion");
    // A comparison that is not significant is neither reproduced nor refuted, and says so.
    let undecided = current.iter().filter(|c| c["not_distinguishable"] == true).count();
    assert_eq!(table["not_distinguishable"].as_u64().unwrap() as usize, undecided);
    assert!(claims.iter().all(|c| !(c["reproduced"] == true && c["not_distinguishable"] == true)));
    let marked = md.lines().filter(|l| l.starts_with("| ≈ not distinguishable")).count();
    assert_eq!(marked, claims.iter().filter(|c| c["not_distinguishable"] == true).count());
    for (k, c) in claims.iter().enumerate() {
        for field in ["figure", "claim", "section", "quote", "criterion", "measured"] {
            assert!(!c[field].as_str().unwrap().is_empty(), "{} has no {field}", c["id"]);
        }
        if let Some(why) = c["revised"].as_str() {
            // The replacement follows, and quotes the same sentence.
            let next = &claims[k + 1];
            assert_eq!(next["replaces"], c["id"]);
            assert_eq!(next["quote"], c["quote"]);
            assert!(why.starts_with("revised: ") && why.contains(next["id"].as_str().unwrap()), "{why}");
        }
    }
    assert!(
        claim(&table, "sim1.directional-consensus")["quote"]
            .as_str()
            .unwrap()
            .contains("general directional consensus")
    );
    // Where the failed claims hold: the section, each sweep's grid, verdict and figure.
    assert!(md.contains("## Where the claims hold"), "{md}");
    let section = md.split_once("## Where the claims hold").unwrap().1;
    for (stem, corner) in [
        ("where-consensus", "| pursuit gain K \\ initial heading spread s (rad) |"),
        ("where-consensus-dwell", "| dwell bound N̄ₐ (s) \\ speed v (m/s) |"),
        ("where-bounded", "| pursuit gain K \\ agents N |"),
        ("where-vicsek", "| gain K_v (1/s) \\ radius R (m) |"),
        ("where-turtlebot-pursuit", "| pursuit gain K \\ sensing latency (s) |"),
        ("where-turtlebot-camouflage", "| camouflage gain K_mc \\ sensing latency (s) |"),
    ] {
        assert!(section.contains(corner), "{stem}: {section}");
        assert!(section.contains(&format!("(figures/{stem}.png)")), "{stem}: {section}");
        for ext in ["png", "svg"] {
            assert!(out.join(format!("figures/{stem}.{ext}")).is_file(), "{stem}.{ext}");
        }
    }
    let verdicts =
        ["It holds only at", "It holds nowhere in the range tried", "It holds everywhere in the range tried"]
            .iter()
            .map(|v| section.matches(v).count())
            .sum::<usize>();
    assert_eq!(verdicts, 6, "{section}");
    for id in [
        "connectivity.stmr-lambda2-zero",
        "connectivity.others-connected",
        "connectivity.stmr-union-rises",
        "connectivity.attentional-work",
        "connectivity.conventional-fades",
        "connectivity.stmr-lambda2-zero.feedback",
        "connectivity.others-connected.feedback",
        "connectivity.others-connected.feedback.as-written",
        "connectivity.stmr-lowest.feedback",
        "connectivity.stmr-union-rises.feedback",
        "connectivity.attentional-work.feedback",
        "connectivity.conventional-fades.feedback",
        "connectivity2.vicsek-cs-converge",
        "connectivity2.ma-wfi-no-convergence",
        "sim1.dwell-bound",
        "sim1c.switching-rate",
        "sim1c.fragmentation",
        "comp_a.ma-wfi-reaches-zero",
        "comp_a.vicsek-faster",
        "comp_a.stmr-rejoins",
        "comp_a.cucker-smale-inert",
        "turtlebot.camouflage-less-variance",
        "turtlebot.pursuit-converges.camera",
        "turtlebot.camouflage-no-collision.camera",
        "turtlebot.camouflage-less-variance.camera",
        "turtlebot.camouflage-less-variance.camera.as-written",
        "turtlebot.camouflage-polarisation.camera",
        "stability.bi-agent",
        "sim1.factions-rejoin",
        "sim1.dwell-trade-off",
        "discussion.scalable",
        "connectivity.attentional-work-equality",
        "connectivity.attentional-work-equality.feedback",
        "connectivity2.stmr-lower-polarisation",
        "sim1.bounded-states.as-written",
        "sim1.bounded-states.printed",
        "sim1.directional-consensus.printed.as-written",
        "comp_a.stmr-rejoins.as-written",
        "compare.stmr-cohesion.as-written",
        "connectivity2.stmr-milling.as-written",
        "connectivity.attentional-work.feedback.as-written",
    ] {
        claim(&table, id);
    }
    // The stability row is decided on both sides of K_a = 0.
    let stability = claim(&table, "stability.bi-agent");
    assert!(stability["measured"].as_str().unwrap().contains("K = -0.1"), "{stability}");
    assert!(stability["measured"].as_str().unwrap().contains("K = 0.1:"), "{stability}");
    // Each camera twin right after its analytic claim, and each printed-flow twin right after
    // its physical one, quoting the same sentence.
    for (k, c) in claims.iter().enumerate() {
        let id = c["id"].as_str().unwrap();
        if let Some(base) = id.strip_suffix(".camera").or_else(|| id.strip_suffix(".printed")) {
            let before = &claims[k - 1];
            assert!(
                before["id"] == base || before["id"] == format!("{base}.as-written"),
                "{} after {}",
                c["id"],
                before["id"]
            );
            assert_eq!(c["quote"], before["quote"]);
        }
    }
    // Camera perception: the agreement table over the quick grid, and its figure.
    let section = md.split_once("## Camera perception").expect("a camera section").1;
    assert!(section.contains("| noise σ \\ pixels P | 90 | 640 |"), "{section}");
    let row = section.lines().find(|l| l.starts_with("| 0.01 |")).expect("the robots' noise row");
    let shares: Vec<f64> =
        row.split('|').filter_map(|c| c.trim().strip_suffix(" %")).map(|c| c.parse().unwrap()).collect();
    assert_eq!(shares.len(), 2, "{row}");
    assert!(shares.iter().all(|s| (0.0..=100.0).contains(s)) && shares[0] < shares[1], "{row}");

    // The gate guarantees the dwell bound: the claim must hold, and it does on the recorded
    // targets of every run with dwell time, checked here over every window.
    assert_eq!(claim(&table, "sim1.dwell-bound")["reproduced"], true);
    let runs = out.join("runs");
    for seed in [1, 2] {
        let dir = runs.join("sim1").join(format!("paper-sim-20-{seed}"));
        let (signals, dt) = signals(&dir);
        let na = 10f64.ln() / 0.7;
        for s in &signals {
            let switches: Vec<usize> =
                (1..s.len()).filter(|&k| matches!((s[k - 1], s[k]), (Some(a), Some(b)) if a != b)).collect();
            for i in 0..switches.len() {
                for j in i..switches.len() {
                    let span = (switches[j] - switches[i]) as f64 * dt;
                    assert!((j - i + 1) as f64 <= 1.0 + span / na + 1e-9);
                }
            }
        }
    }

    // Final polarisation of the runs with dwell, from the recorded headings.
    let polarisation = |poses: &[(f64, f64, f64)]| {
        let n = poses.len() as f64;
        let (c, s) = poses.iter().fold((0.0, 0.0), |(c, s), p| (c + p.2.cos() / n, s + p.2.sin() / n));
        c.hypot(s)
    };
    let mean_p = [1, 2]
        .iter()
        .map(|seed| polarisation(&final_poses(&runs.join("sim1").join(format!("paper-sim-20-{seed}")))))
        .sum::<f64>()
        / 2.0;
    let c = claim(&table, "sim1.directional-consensus");
    assert!((c["values"]["mean_final_polarisation"].as_f64().unwrap() - mean_p).abs() < 1e-9);
    assert_eq!(c["reproduced"], mean_p >= 0.8);

    // Attentional work of each controller, from each run's metrics.csv.
    let w = claim(&table, "connectivity.attentional-work");
    for (label, kind) in
        [("STMR", "stmr-pursuit"), ("MA-WFI", "ma-wfi"), ("Vicsek", "vicsek"), ("Cucker–Smale", "cucker-smale")]
    {
        let dir = runs.join("connectivity").join(format!("connectivity-50-{kind}-1"));
        let recorded = last_metric(&dir, "attentional_work");
        assert!((w["values"][label].as_f64().unwrap() - recorded).abs() <= 1e-9 * recorded.max(1.0), "{label}");
    }
    // The same under the feedback weighting, recomputed from each run's log by the report.
    let w = claim(&table, "connectivity.attentional-work.feedback");
    assert_eq!(w["quote"], claim(&table, "connectivity.attentional-work")["quote"]);
    for (label, kind) in
        [("STMR", "stmr-pursuit"), ("MA-WFI", "ma-wfi"), ("Vicsek", "vicsek"), ("Cucker–Smale", "cucker-smale")]
    {
        let dir = runs.join("connectivity").join(format!("connectivity-50-{kind}-1"));
        let o = Command::new(bin("stmr-monitor"))
            .arg("report")
            .arg(&dir)
            .args(["--weights", "feedback", "--json", "--out"])
            .arg(tmp.path().join(format!("report-{kind}")))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let report: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["weights"], "feedback");
        let recomputed = report["final_metrics"]["attentional_work"].as_f64().unwrap();
        assert!((w["values"][label].as_f64().unwrap() - recomputed).abs() <= 1e-9 * recomputed.max(1.0), "{label}");
        // A weighting of its own: not the recorded (coupling) work.
        assert_ne!(recomputed, last_metric(&dir, "attentional_work"), "{label}");
    }
    // λ₂ of STMR's instantaneous graph, the largest recorded value.
    let text = std::fs::read_to_string(runs.join("connectivity/connectivity-50-stmr-pursuit-1/metrics.csv")).unwrap();
    let max_l2 = text.lines().skip(1).map(|l| l.split(',').nth(2).unwrap().parse::<f64>().unwrap()).fold(0.0, f64::max);
    let z = claim(&table, "connectivity.stmr-lambda2-zero");
    assert_eq!(z["values"]["max_lambda2"].as_f64().unwrap(), max_l2);
    assert_eq!(z["reproduced"], max_l2 <= 1e-9);

    // Every run directory can be re-reported from its log alone (it is a normal run directory);
    // a camera trial's log says how its agents perceived.
    let o = Command::new(bin("stmr-monitor"))
        .arg("report")
        .arg(runs.join("turtlebot/turtlebot-5-stmr-camouflage-trial1-1"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for trial in 1..=4 {
        for kind in ["stmr-pursuit", "stmr-camouflage"] {
            let dir = runs.join(format!("turtlebot-camera/turtlebot-5-camera-{kind}-trial{trial}-1"));
            let summary: Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
            assert_eq!(summary["scenario"]["render"]["flow"], "image", "{}", dir.display());
            assert_eq!(summary["scenario"]["camera"]["seed"], trial, "{}", dir.display());
        }
    }

    // Deterministic: the same suite again gives the same table, byte for byte.
    let again = tmp.path().join("b");
    paper(&again);
    assert_eq!(std::fs::read(out.join("claims.json")).unwrap(), std::fs::read(again.join("claims.json")).unwrap());
}
