//! The paper's figures, redrawn from the suite's runs (one PNG + SVG per paper figure).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use stmr_metrics::MetricsRow;
use stmr_monitor::plot::{LinePlot, Panel, PlotError, Series, Trajectory, grid_plot};
use stmr_proto::EdgeWeight;

use super::claims::ClaimsTable;
use super::measure::{average_dwell_series, centroid, switch_ticks, trial_spread, unwrap};
use super::setups::{COMPARED, label};
use super::{RunData, Runs};

const TIME: &str = "time (s)";

fn line(title: &str, y: &str, series: Vec<Series>) -> LinePlot {
    LinePlot { title: title.to_owned(), x_label: TIME.to_owned(), y_label: y.to_owned(), series }
}

fn paths(r: &RunData) -> Vec<Trajectory> {
    (0..r.agents()).map(|i| Trajectory { label: format!("agent {i}"), points: r.path(i), band: Vec::new() }).collect()
}

/// One trajectory panel per initial condition.
fn trajectory_panels(runs: &[RunData]) -> Vec<Panel> {
    runs.iter()
        .map(|r| Panel::Trajectories {
            title: format!("initial condition {}", r.scenario.seed),
            paths: paths(r),
            walls: None,
        })
        .collect()
}

/// Draw every figure into `dir`; returns the PNG paths in paper order.
pub fn draw_all(runs: &Runs, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let mut out = Vec::new();
    // Draw `panels` as `dir/<stem>.png|svg` and note the PNG.
    let mut save = |stem: &str, title: &str, panels: &[Panel], columns: usize| {
        let p = dir.join(stem);
        out.push(p.with_extension("png"));
        grid_plot(title, panels, columns, &p.with_extension("png"), &p.with_extension("svg"))
    };

    save(
        "sim1a-trajectories",
        "Fig. sim1a — trajectories of 20 STMR agents with the dwell-time bound (○ start, ● end)",
        &trajectory_panels(&runs.dwell),
        3,
    )?;

    let headings: Vec<Panel> = runs
        .dwell
        .iter()
        .map(|r| {
            let series = (0..r.agents())
                .map(|i| Series {
                    label: format!("agent {i}"),
                    points: r.t.iter().copied().zip(unwrap(&r.headings(i))).collect(),
                })
                .collect();
            Panel::Line(line(&format!("initial condition {}", r.scenario.seed), "heading θ (rad, unwrapped)", series))
        })
        .collect();
    save("sim1b-headings", "Fig. sim1b — orientations of the 20 agents with the dwell-time bound", &headings, 3)?;

    save(
        "sim1c-trajectories-nodwell",
        "Fig. sim1c — trajectories without the dwell-time bound (same initial conditions)",
        &trajectory_panels(&runs.nodwell),
        3,
    )?;

    let (seed, agent) = runs.suite.simexp2();
    let pick = |rs: &[RunData]| rs.iter().find(|r| r.scenario.seed == seed).cloned();
    if let (Some(with), Some(without)) = (pick(&runs.dwell), pick(&runs.nodwell)) {
        let i = agent as usize;
        let signal = |r: &RunData, name: &str| Series {
            label: name.to_owned(),
            points: r.t.iter().copied().zip(r.signal(i).iter().map(|t| t.map_or(f64::NAN, f64::from))).collect(),
        };
        // A gap (NaN) at every switch, so the sawtooth's drops are not drawn as lines.
        let adt = |r: &RunData, name: &str| {
            let switches = switch_ticks(&r.signal(i));
            let values = average_dwell_series(&r.t, &switches);
            let mut points = Vec::with_capacity(r.t.len() + switches.len());
            let mut next = switches.iter().peekable();
            for (k, (&t, v)) in r.t.iter().zip(values).enumerate() {
                if next.next_if(|&&s| s == k).is_some() {
                    points.push((t, f64::NAN));
                }
                points.push((t, v));
            }
            Series { label: name.to_owned(), points }
        };
        let na = with.scenario.dwell.average_dwell_time();
        let end = with.t.last().copied().unwrap_or(0.0);
        let bound =
            Series { label: format!("minimum average dwell time Na = {na:.2} s"), points: vec![(0.0, na), (end, na)] };
        let panels = [
            Panel::Step(line(
                &format!("Switching signal of agent {agent} (initial condition {seed})"),
                "tracked agent (id)",
                vec![signal(&with, "with dwell time"), signal(&without, "without dwell time")],
            )),
            Panel::Line(line(
                &format!("Average dwell time (t − t₀)/N_σ of agent {agent}"),
                "average dwell time (s)",
                vec![adt(&with, "with dwell time"), adt(&without, "without dwell time"), bound],
            )),
        ];
        save("simexp2-switching", "Fig. simexp2 — switching signal and average dwell time of one agent", &panels, 1)?;
    }

    let controlled = |rs: &[RunData], what: fn(&RunData) -> Vec<f64>| -> Vec<Series> {
        COMPARED
            .iter()
            .zip(rs)
            .map(|(k, r)| Series { label: label(*k).to_owned(), points: r.t.iter().copied().zip(what(r)).collect() })
            .collect()
    };
    let mut heading = controlled(&runs.comp_a, |r| r.headings(0));
    let end = runs.comp_a.first().and_then(|r| r.t.last().copied()).unwrap_or(0.0);
    heading.push(Series { label: "θ* = 0".to_owned(), points: vec![(0.0, 0.0), (end, 0.0)] });
    let distance = controlled(&runs.comp_a, |r| {
        r.poses
            .iter()
            .map(|ps| {
                let ring: Vec<(f64, f64)> = ps.iter().skip(1).map(|p| (p.x, p.y)).collect();
                let c = centroid(&ring);
                ps.first().map_or(f64::NAN, |p| (p.x - c.0).hypot(p.y - c.1))
            })
            .collect()
    });
    let panels = [
        Panel::Line(line("Heading of the controlled agent", "heading θ (rad)", heading)),
        Panel::Line(line("Distance of the controlled agent from the formation's centre", "distance (m)", distance)),
    ];
    save(
        "comp_a-single-controlled",
        "Fig. comp_a — one controlled agent (offset 0.4 rad) in a formation of 16 non-reactive agents",
        &panels,
        2,
    )?;

    let panels: Vec<Panel> = COMPARED
        .iter()
        .zip(&runs.compare)
        .map(|(k, r)| Panel::Trajectories { title: label(*k).to_owned(), paths: paths(r), walls: None })
        .collect();
    save(
        "compare-all-controlled",
        "Fig. compare — every agent controlled, same initial conditions (○ start, ● end)",
        &panels,
        2,
    )?;

    type Field = fn(&MetricsRow) -> f64;
    let metric_under = |w: EdgeWeight, title: &str, y: &str, f: Field| {
        let series = COMPARED
            .iter()
            .zip(&runs.connectivity)
            .map(|(k, r)| Series {
                label: label(*k).to_owned(),
                points: r.under(w).iter().map(|m| (m.t, f(m))).collect(),
            })
            .collect();
        Panel::Line(line(title, y, series))
    };
    let metric = |title: &str, y: &str, f: Field| metric_under(EdgeWeight::Coupling, title, y, f);
    let n = runs.connectivity.first().map_or(0, RunData::agents);
    for (w, stem, weights) in [
        (EdgeWeight::Coupling, "connectivity-lambda2", "edges weighted by the laws' coupling coefficients"),
        (
            EdgeWeight::Feedback,
            "connectivity-lambda2-feedback",
            "edges weighted by the magnitude of each neighbour's feedback term",
        ),
    ] {
        let panels = [
            metric_under(w, "Instantaneous graph", "λ₂(G)", |m| m.lambda2),
            metric_under(w, "Union graph over time", "λ₂(G∪)", |m| m.lambda2_union),
            metric_under(w, "Attentional work", "W = ∫ λ₂(G∪) dt (s)", |m| m.attentional_work),
        ];
        save(
            stem,
            &format!("Fig. connectivity — algebraic connectivity of the interaction graphs, N = {n}, {weights}"),
            &panels,
            3,
        )?;
    }
    let panels = [
        metric("Polarisation", "polarisation", |m| m.polarisation),
        metric("Mean heading", "mean heading (rad)", |m| m.mean_heading),
        metric("Heading variance", "heading variance (rad²)", |m| m.heading_variance),
    ];
    save(
        "connectivity2-headings",
        &format!("Fig. connectivity2 — polarisation, mean heading and heading variance, N = {n}"),
        &panels,
        3,
    )?;

    let banded = |rs: &[RunData], title: &str| {
        let trials: Vec<Vec<Vec<(f64, f64)>>> =
            rs.iter().map(|r| (0..r.poses.len()).map(|k| r.positions(k)).collect()).collect();
        let spread = trial_spread(&trials);
        let paths = spread
            .mean
            .into_iter()
            .zip(spread.rms)
            .enumerate()
            .map(|(i, (points, band))| Trajectory { label: format!("agent {i}"), points, band })
            .collect();
        // The arena's walls, centred on the origin as the contact model holds them.
        let walls = rs.first().map(|r| &r.scenario.contact).filter(|c| c.enabled && c.arena_width > 0.0).map(|c| {
            let (w, h) = (c.arena_width / 2.0, c.arena_height / 2.0);
            [(-w, -h), (w, h)]
        });
        Panel::Trajectories { title: format!("{title} ({} trials)", rs.len()), paths, walls }
    };
    let panels = [banded(&runs.pursuit, "Pure pursuit"), banded(&runs.camouflage, "Motion camouflage")];
    save(
        "turtlebot-trials",
        "Turtlebot experiment, simulated — mean paths; grey: spread over the trials; black: arena",
        &panels,
        2,
    )?;
    let panels = [banded(&runs.pursuit_camera, "Pure pursuit"), banded(&runs.camouflage_camera, "Motion camouflage")];
    save(
        "turtlebot-camera-trials",
        "Turtlebots with camera perception, simulated — mean paths; grey: spread; black: arena",
        &panels,
        2,
    )?;
    Ok(out)
}

/// `paper.md`: the figures (relative to `out`) and the claims table.
#[must_use]
pub fn page(figures: &[PathBuf], table: &ClaimsTable, out: &Path) -> String {
    let mut md = String::from("# STMR swarming (Billah & Faruque), regenerated\n\n");
    for f in figures {
        let rel = f.strip_prefix(out).unwrap_or(f);
        let name = f.file_stem().and_then(|s| s.to_str()).unwrap_or("figure");
        let _ = writeln!(md, "![{name}]({})\n", rel.display());
    }
    md.push_str(&table.markdown().replacen("# The paper's claims, tested", "## The paper's claims, tested", 1));
    md
}
