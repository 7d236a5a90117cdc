//! `stmr sim` end to end, checked against independent truth: byte-identical reruns, exact
//! unicycle arcs between recorded rows, the dwell bound on every window of every agent's
//! switching signal, and a never-decreasing λ₂ of the union graph.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::Command;

use stmr_agent::dwell::{DWELL_CHECK_TOLERANCE, worst_dwell_excess};
use stmr_tests::bin;

fn sim(args: &[&str], out: &Path) -> std::process::Output {
    // Kept apart from `stmr_tests::sim`: these tests read the command's stdout.
    let o = Command::new(bin("stmr")).arg("sim").args(args).arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "stmr sim {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    o
}

#[derive(Debug, Clone)]
struct Row {
    tick: u64,
    t: f64,
    agent: u32,
    x: f64,
    y: f64,
    theta: f64,
    v: f64,
    omega: f64,
    target: Option<u32>,
}

fn trajectories(dir: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("tick,t,agent,x,y,theta,v,omega,target"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 9, "{l}");
            Row {
                tick: f[0].parse().unwrap(),
                t: f[1].parse().unwrap(),
                agent: f[2].parse().unwrap(),
                x: f[3].parse().unwrap(),
                y: f[4].parse().unwrap(),
                theta: f[5].parse().unwrap(),
                v: f[6].parse().unwrap(),
                omega: f[7].parse().unwrap(),
                target: (!f[8].is_empty()).then(|| f[8].parse().unwrap()),
            }
        })
        .collect()
}

fn metrics(dir: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "tick,t,lambda2,lambda2_union,attentional_work,polarisation,mean_heading,heading_variance,circular_variance"
        )
    );
    lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect()
}

#[test]
fn two_runs_of_the_same_scenario_and_seed_are_byte_identical() {
    let tmp = tempfile::tempdir().unwrap();
    for (scenario, extra) in [("paper-sim-20", vec![]), ("default", vec!["--set", "duration=10"])] {
        let (a, b) = (tmp.path().join(format!("{scenario}-a")), tmp.path().join(format!("{scenario}-b")));
        let mut args = vec![scenario, "--seed", "3"];
        args.extend(&extra);
        sim(&args, &a);
        sim(&args, &b);
        for file in ["trajectories.csv", "metrics.csv"] {
            let (x, y) = (std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap());
            assert!(x.len() > 1000);
            assert!(x == y, "{scenario}: {file} differs between identical runs");
        }
        // A different seed is a different run.
        let c = tmp.path().join(format!("{scenario}-c"));
        let mut args = vec![scenario, "--seed", "4"];
        args.extend(&extra);
        sim(&args, &c);
        assert_ne!(
            std::fs::read(a.join("trajectories.csv")).unwrap(),
            std::fs::read(c.join("trajectories.csv")).unwrap()
        );
    }
}

/// Exact unicycle arc (closed form with the division by ω), independent of the world library.
fn arc(r: &Row, v: f64, omega: f64, dt: f64) -> (f64, f64) {
    if omega.abs() < 1e-6 {
        let h = 0.5 * omega * dt;
        (r.x + v * dt * (r.theta.cos() - h * r.theta.sin()), r.y + v * dt * (r.theta.sin() + h * r.theta.cos()))
    } else {
        let rad = v / omega;
        (
            r.x + rad * ((r.theta + omega * dt).sin() - r.theta.sin()),
            r.y - rad * ((r.theta + omega * dt).cos() - r.theta.cos()),
        )
    }
}

#[test]
fn paper_run_directory_is_complete_and_physically_consistent() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let out = sim(&["paper-sim-20", "--seed", "1", "--json"], &dir);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let on_disk: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["ticks"], on_disk["ticks"]);
    assert_eq!(
        (summary["n"].as_u64(), summary["ticks"].as_u64(), summary["seed"].as_u64()),
        (Some(20), Some(1000), Some(1))
    );
    assert_eq!(summary["scenario"]["name"], "paper-sim-20");
    assert_eq!(summary["agents"].as_array().unwrap().len(), 20);
    assert!(summary["wall_seconds"].as_f64().unwrap() > 0.0);

    let rows = trajectories(&dir);
    assert_eq!(rows.len(), 20 * 1001);
    let dt = 0.05;
    for (i, r) in rows.iter().enumerate() {
        assert_eq!((r.tick, r.agent), ((i / 20) as u64, (i % 20) as u32));
        assert_eq!(r.t, r.tick as f64 * dt);
        assert!(r.target.is_some_and(|t| t != r.agent && t < 20), "{r:?}");
        assert!(r.v.abs() <= 0.22 && r.omega.abs() <= 2.84);
        if r.tick == 0 {
            assert_eq!((r.v, r.omega), (0.10, 0.0));
        } else {
            // Row k holds the pose reached by moving from row k−1 with the command recorded in row k.
            let prev = &rows[i - 20];
            let (x, y) = arc(prev, r.v, r.omega, dt);
            assert!((x - r.x).abs() < 1e-12 && (y - r.y).abs() < 1e-12, "{prev:?} -> {r:?}");
            let dtheta = stmr_proto::wrap_angle(r.theta - prev.theta - r.omega * dt);
            assert!(dtheta.abs() < 1e-12);
            // Pursuit: the speed is the scenario's and ω = K·γ to the target tracked at k−1.
            assert_eq!(r.v, 0.10);
            let tg = &rows[i - 20 - prev.agent as usize + prev.target.unwrap() as usize];
            let gamma = stmr_proto::wrap_angle((tg.y - prev.y).atan2(tg.x - prev.x) - prev.theta);
            assert!((r.omega - 0.1 * gamma).abs() < 1e-12, "{prev:?} {r:?}");
        }
    }

    let m = metrics(&dir);
    assert_eq!(m.len(), 1001);
    let mut work = 0.0;
    for k in 0..m.len() {
        assert_eq!(m[k][0], k as f64);
        if k > 0 {
            assert!(m[k][3] >= m[k - 1][3], "λ₂(G∪) decreased at tick {k}");
            work += 0.5 * dt * (m[k][3] + m[k - 1][3]);
        }
        assert!((m[k][4] - work).abs() < 1e-9 * (1.0 + work));
        // Every agent attends to one other: N edges cannot connect N nodes into a tree plus
        // nothing else unless the functional graph is one component; λ₂(G) ≤ λ₂(G∪) always.
        assert!(m[k][2] <= m[k][3] + 1e-9);
        assert!((m[k][8] - (1.0 - m[k][5])).abs() < 1e-12);
    }
}

/// Switch ticks of every agent from the recorded target column.
fn switch_ticks(rows: &[Row], n: usize) -> Vec<Vec<u64>> {
    let mut out = vec![Vec::new(); n];
    for (i, r) in rows.iter().enumerate().skip(n) {
        let prev = rows[i - n].target;
        if prev.is_some() && r.target != prev {
            out[r.agent as usize].push(r.tick);
        }
    }
    out
}

#[test]
fn recorded_switching_signals_respect_the_dwell_bound_on_every_window() {
    let tmp = tempfile::tempdir().unwrap();
    let (with, without) = (tmp.path().join("dwell"), tmp.path().join("nodwell"));
    sim(&["paper-sim-20", "--seed", "2"], &with);
    sim(&["paper-sim-20-nodwell", "--seed", "2"], &without);
    let (n0, na, dt) = (1.0, 10f64.ln() / 0.7, 0.05);
    let dwell = switch_ticks(&trajectories(&with), 20);
    for (agent, ticks) in dwell.iter().enumerate() {
        // Every window [s, t] between switches: N_σ ≤ N₀ + (t − s)/N_a (up to the check's rounding).
        if let Some(w) = worst_dwell_excess(ticks, dt, n0, na) {
            assert!(w.excess <= DWELL_CHECK_TOLERANCE, "agent {agent}: {w:?}");
        }
    }
    let with_count: usize = dwell.iter().map(Vec::len).sum();
    let without_count: usize = switch_ticks(&trajectories(&without), 20).iter().map(Vec::len).sum();
    assert!(with_count > 20, "{with_count}");
    assert!(without_count > 3 * with_count, "without dwell {without_count} vs with {with_count}");
    // The summary's per-agent counts are the recorded switching signal's.
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(with.join("summary.json")).unwrap()).unwrap();
    for (agent, ticks) in dwell.iter().enumerate() {
        assert_eq!(s["agents"][agent]["switches"].as_u64(), Some(ticks.len() as u64));
    }
}

#[test]
fn a_bad_scenario_file_is_rejected_naming_file_line_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let good =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../proto/config/scenarios/paper-sim-20.toml"))
            .unwrap();
    let cases = [
        (good.replace("\nepsilon = 0.3", "\nepsilon = 0.3\nepsylon = 0.2"), "dwell.epsylon"),
        (good.replace("agents = 20", "agents = \"twenty\""), "agents"),
        (good.replace("\nepsilon = 0.3", "\nepsilon = 1.5"), "dwell.epsilon"),
        (good.replace("dt = 0.05", "dt = -0.05"), "dt"),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        let path = tmp.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let line = text.lines().position(|l| l.starts_with(field.rsplit('.').next().unwrap())).unwrap() + 1;
        let o =
            Command::new(bin("stmr")).arg("sim").arg(&path).arg("--out").arg(tmp.path().join("out")).output().unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        let expect = format!("{}:{line}: field `{field}`", path.display());
        assert!(err.contains(&expect), "expected {expect:?} in {err:?}");
        assert!(!tmp.path().join("out").exists(), "nothing is written for a bad scenario");
    }
}

#[test]
fn the_report_recomputed_from_the_run_log_equals_the_runs_metrics_and_survives_damage() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    sim(&["default", "--seed", "2", "--set", "duration=10"], &run);
    let report = |dir: &Path, out: &Path| {
        Command::new(bin("stmr-monitor")).arg("report").arg(dir).arg("--out").arg(out).output().unwrap()
    };
    let o = report(&run, &tmp.path().join("r"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let full = std::fs::read(run.join("metrics.csv")).unwrap();
    assert_eq!(std::fs::read(tmp.path().join("r/metrics.csv")).unwrap(), full);
    let md = std::fs::read_to_string(tmp.path().join("r/report.md")).unwrap();
    assert!(md.contains("| agent | switches |") && md.contains("201 ticks recorded"), "{md}");
    // An earlier report is replaced with --force only, and never beside a file of the user's.
    let o = report(&run, &tmp.path().join("r"));
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--force"));
    let forced = |dir: &Path, out: &Path| {
        Command::new(bin("stmr-monitor")).arg("report").arg(dir).arg("--out").arg(out).arg("--force").output().unwrap()
    };
    assert!(forced(&run, &tmp.path().join("r")).status.success());
    std::fs::write(tmp.path().join("r/plots/mine.txt"), "mine").unwrap();
    let o = forced(&run, &tmp.path().join("r"));
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("plots/mine.txt"));
    assert_eq!(std::fs::read_to_string(tmp.path().join("r/plots/mine.txt")).unwrap(), "mine");
    assert!(tmp.path().join("r/report.md").is_file());

    // Truncate the log in the middle of a record, and flip a byte in another copy.
    let log = std::fs::read(run.join("run.log")).unwrap();
    let cut = tmp.path().join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    std::fs::write(cut.join("run.log"), &log[..log.len() / 2]).unwrap();
    let flipped = tmp.path().join("flipped");
    std::fs::create_dir_all(&flipped).unwrap();
    let mut bad = log.clone();
    let i = log.len() / 3;
    bad[i] ^= 0x10;
    std::fs::write(flipped.join("run.log"), &bad).unwrap();
    for dir in [cut, flipped] {
        let o = report(&dir, &dir.join("r"));
        assert_eq!(o.status.code(), Some(3), "a damaged log is reported with its own exit code");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("damaged at record "), "{err}");
        // Everything before the damage is reported, identically.
        let partial = std::fs::read(dir.join("r/metrics.csv")).unwrap();
        assert!(partial.len() > 200 && partial.len() < full.len());
        assert!(full.starts_with(&partial), "{}: partial metrics differ from the full run", dir.display());
        let record: usize = err.split("damaged at record ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
        // Records are the header, then one per tick: the report holds exactly the ticks before.
        assert_eq!(String::from_utf8_lossy(&partial).lines().count() - 1, record - 1);
    }
}

#[test]
fn compare_overlays_several_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    sim(&["paper-sim-20", "--set", "duration=3", "--no-report"], &a);
    sim(&["paper-sim-20", "--set", "duration=3", "--set", "controller.kind=cucker-smale", "--no-report"], &b);
    let out = tmp.path().join("cmp");
    let o = Command::new(bin("stmr-monitor")).arg("compare").arg(&a).arg(&b).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(
        md.contains("paper-sim-20 stmr-pursuit (seed 1) | 61 |")
            && md.contains("paper-sim-20 cucker-smale (seed 1) | 61 |"),
        "{md}"
    );
    for stem in ["lambda2", "lambda2_union", "attentional_work", "polarisation", "mean_heading", "heading_variance"] {
        let png = std::fs::read(out.join(format!("plots/{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(out.join(format!("plots/{stem}.svg"))).unwrap();
        assert!(svg.contains("cucker-smale"), "{stem}.svg has no legend entry for the second run");
    }
    // Two runs that differ only in their sensing are labelled by that difference; two runs of the
    // same scenario, by their directories.
    let (c, d) = (tmp.path().join("c"), tmp.path().join("d"));
    sim(&["paper-sim-20", "--set", "duration=3", "--set", "sensing.position_noise=0.02", "--no-report"], &c);
    sim(&["paper-sim-20", "--set", "duration=3", "--no-report"], &d);
    let o = Command::new(bin("stmr-monitor"))
        .arg("compare")
        .arg(&a)
        .arg(&c)
        .arg(&d)
        .arg("--out")
        .arg(&out)
        .arg("--force")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    let labels: Vec<&str> =
        md.lines().skip(4).take(3).map(|l| l.trim_start_matches("| ").split(" | ").next().unwrap()).collect();
    assert!(
        labels[0].contains("sensing.position_noise=0.0]") && labels[0].ends_with(a.to_str().unwrap()),
        "{labels:?}"
    );
    assert!(labels[1].contains("sensing.position_noise=0.02]"), "{labels:?}");
    assert!(labels[2].ends_with(d.to_str().unwrap()), "{labels:?}");
}

#[test]
fn a_closed_stdout_is_not_a_crash() {
    // `stmr scenarios | head -0`: the reader is gone before stmr writes a byte.
    let mut child = Command::new(bin("stmr"))
        .arg("scenarios")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{:?}: {}", o.status, String::from_utf8_lossy(&o.stderr));
}

#[test]
fn man_pages_and_completions_come_from_the_binaries_own_arguments() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("docs");
    let o = Command::new(bin("stmr")).arg("docs").arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (name, option) in [
        ("stmr", "--no-report"),
        ("stmr-agent", "--scenario-timeout"),
        ("stmr-world", "--deadline-ms"),
        ("stmr-monitor", "--exit-when-done"),
    ] {
        let man = std::fs::read_to_string(out.join(format!("man/{name}.1"))).unwrap();
        assert!(
            man.starts_with(".ie") || man.starts_with(".TH"),
            "{name}.1 is no man page: {}",
            &man[..man.len().min(200)]
        );
        // Its pages, the subcommands' included, document the option.
        let pages: String = std::fs::read_dir(out.join("man"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with(name))
            .map(|p| std::fs::read_to_string(p).unwrap())
            .collect();
        assert!(pages.contains(&option.replace('-', "\\-")), "the man pages of {name} lack {option}");
        let bash = out.join(format!("completions/bash/{name}"));
        let text = std::fs::read_to_string(&bash).unwrap();
        assert!(text.contains(option), "the {name} bash completion lacks {option}");
        // The script is valid bash, and registers a completion for the binary.
        let check = Command::new("bash").arg("-n").arg(&bash).output().unwrap();
        assert!(check.status.success(), "{}: {}", bash.display(), String::from_utf8_lossy(&check.stderr));
        assert!(text.contains("complete -F") && text.contains(name), "{name}");
        assert!(out.join(format!("completions/zsh/_{name}")).is_file());
        assert!(out.join(format!("completions/fish/{name}.fish")).is_file());
    }
    // A page per subcommand, as stmr.1's list of them names them; none for a hidden one.
    for sub in ["sim", "up", "router", "bench", "paper", "deploy", "deploy-render", "docs"] {
        let page = std::fs::read_to_string(out.join(format!("man/stmr-{sub}.1"))).unwrap();
        assert!(page.contains(".SH SYNOPSIS"), "stmr-{sub}.1");
    }
    assert!(!out.join("man/stmr-floor.1").exists(), "a hidden subcommand is documented");
    // The scenario file format has its page, the annotated scenario of docs/running.md.
    let format = std::fs::read_to_string(out.join("man/stmr-scenario.5")).unwrap();
    assert!(format.starts_with(".TH STMR-SCENARIO 5"), "{format}");
    for key in ["min_separation", "[camera]", "[contact]", "omega_max"] {
        assert!(format.contains(key), "stmr-scenario.5 lacks {key}");
    }
    let o = Command::new(bin("stmr")).args(["scenarios", "--format"]).output().unwrap();
    let text = String::from_utf8(o.stdout).unwrap();
    let s = stmr_config::Scenario::from_toml_str(&text, "format").unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!((s.agents, s.name.as_str()), (20, "my-run"));
    // Every binary's --help says how to get its man page and completions.
    for name in ["stmr", "stmr-agent", "stmr-world", "stmr-monitor"] {
        let help = Command::new(bin(name)).arg("--help").output().unwrap();
        let help = String::from_utf8_lossy(&help.stdout);
        assert!(help.contains("--man-page") && help.contains("--completions SHELL"), "{name} --help: {help}");
    }
    // Standard output, too: one page with every subcommand's options.
    let o = Command::new(bin("stmr-world")).arg("--man-page").output().unwrap();
    let page = String::from_utf8(o.stdout).unwrap();
    assert!(page.contains("stmr\\-world relay") && page.contains("\\-\\-watchdog\\-ms"), "{page}");
}
