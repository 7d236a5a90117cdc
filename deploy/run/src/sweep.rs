//! `stmr sweep`: one scenario over a grid of parameter values and seeds, every run in process
//! (the same model code as `stmr sim`, so a sweep's run with `--keep-runs` is `stmr sim`'s run of
//! the same point and seed byte for byte), on all cores, resumable, summarised per run and per
//! grid point.
//!
//! This module has the pure parts (grid and seed parsing, the points, one run's measures, the
//! statistics over seeds) and the file outputs; running the whole sweep (threads, resuming,
//! interruption) is [`crate::sweep_run`].

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use stmr_config::Scenario;
use stmr_metrics::{MetricsRow, Tracker};
use stmr_proto::{AgentId, Pose};
use stmr_rundir::Recorder;

use crate::sim::Simulation;
use crate::simulate::RunError;

/// A bad `--grid` or `--seeds`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{arg}: {reason}")]
pub struct GridError {
    /// The argument as given (`--grid controller.gain=…`, `--seeds …`).
    pub arg: String,
    pub reason: String,
}

/// One axis of the grid: a scenario key and its values (TOML values, as `--set` takes them).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Axis {
    pub key: String,
    pub values: Vec<String>,
}

/// The most points a grid may have (every point runs every seed).
pub const MAX_POINTS: usize = 100_000;

/// A computed grid value to 6 significant digits, shortest form: what the runs use is what the
/// tables and figures show (and what one types to `stmr sim --set` to repeat a point).
fn clean(v: f64) -> String {
    let v: f64 = format!("{v:.5e}").parse().unwrap_or(v);
    // `0` rather than `-0`.
    if v == 0.0 { "0".to_owned() } else { format!("{v}") }
}

/// Parse `KEY=VALUES`: a list `a,b,c` (any TOML values or bare words), a linear range
/// `FROM:TO:COUNT` (COUNT ≥ 2 values from FROM to TO inclusive), or a logarithmic range
/// `log:FROM:TO:COUNT` (FROM and TO > 0).
pub fn parse_axis(arg: &str) -> Result<Axis, GridError> {
    let bad = |reason: String| GridError { arg: format!("--grid {arg}"), reason };
    let (key, spec) = arg.split_once('=').ok_or_else(|| bad("is not KEY=VALUES".into()))?;
    let (key, spec) = (key.trim(), spec.trim());
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(bad(format!("{key:?} is not a scenario key")));
    }
    if spec.is_empty() {
        return Err(bad("no values".into()));
    }
    let number = |s: &str, what: &str| -> Result<f64, GridError> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(format!("{what} {s:?} is not a finite number")))
    };
    let count = |s: &str| -> Result<usize, GridError> {
        match s.trim().parse::<usize>() {
            Ok(n) if (2..=MAX_POINTS).contains(&n) => Ok(n),
            _ => Err(bad(format!("the count {s:?} must be a whole number from 2 to {MAX_POINTS}"))),
        }
    };
    let values: Vec<String> = if let Some(range) = spec.strip_prefix("log:") {
        let parts: Vec<&str> = range.split(':').collect();
        let [from, to, n] = parts[..] else {
            return Err(bad(format!("a log range is log:FROM:TO:COUNT, got {spec:?}")));
        };
        let (a, b, n) = (number(from, "FROM")?, number(to, "TO")?, count(n)?);
        if a <= 0.0 || b <= 0.0 {
            return Err(bad(format!("a log range needs FROM and TO > 0, got {a} and {b}")));
        }
        let (la, lb) = (a.ln(), b.ln());
        (0..n).map(|i| clean((la + (lb - la) * i as f64 / (n - 1) as f64).exp())).collect()
    } else if spec.contains(':') && !spec.contains(',') {
        let parts: Vec<&str> = spec.split(':').collect();
        let [from, to, n] = parts[..] else {
            return Err(bad(format!("a linear range is FROM:TO:COUNT, got {spec:?}")));
        };
        let (a, b, n) = (number(from, "FROM")?, number(to, "TO")?, count(n)?);
        // Each value from both ends, so that FROM and TO come out exact.
        (0..n).map(|i| clean((a * (n - 1 - i) as f64 + b * i as f64) / (n - 1) as f64)).collect()
    } else {
        let values: Vec<String> = spec.split(',').map(|v| v.trim().to_owned()).collect();
        if values.iter().any(String::is_empty) {
            return Err(bad(format!("an empty value in {spec:?}")));
        }
        values
    };
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = values.iter().find(|v| !seen.insert(v.as_str())) {
        return Err(bad(format!("{dup} is given twice")));
    }
    Ok(Axis { key: key.to_owned(), values })
}

/// Parse `--seeds`: `1-10`, `1,2,5`, or one seed.
pub fn parse_seeds(arg: &str) -> Result<Vec<u64>, GridError> {
    let bad = |reason: String| GridError { arg: format!("--seeds {arg}"), reason };
    let one = |s: &str| s.trim().parse::<u64>().map_err(|_| bad(format!("{s:?} is not a seed (a whole number)")));
    let seeds: Vec<u64> = if let Some((a, b)) = arg.split_once('-') {
        let (a, b) = (one(a)?, one(b)?);
        if b < a {
            return Err(bad(format!("the range ends ({b}) before it starts ({a})")));
        }
        if b - a >= 100_000 {
            return Err(bad("more than 100,000 seeds".into()));
        }
        (a..=b).collect()
    } else {
        arg.split(',').map(one).collect::<Result<_, _>>()?
    };
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = seeds.iter().find(|s| !seen.insert(**s)) {
        return Err(bad(format!("seed {dup} is given twice")));
    }
    Ok(seeds)
}

/// Every grid point, the first axis varying slowest: for each point, its `(key, value)` pairs.
#[must_use]
pub fn points(axes: &[Axis]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for axis in axes {
        out = out
            .into_iter()
            .flat_map(|p| {
                axis.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push((axis.key.clone(), v.clone()));
                    q
                })
            })
            .collect();
    }
    out
}

/// A measure's name in words (for titles).
fn measure_name(name: &str) -> String {
    name.replace('_', " ")
}

/// A measure's axis label, with its unit, and the values it can take (its interval is drawn
/// within them).
fn measure_axis(name: &str) -> (&'static str, (f64, f64)) {
    match name {
        "final_polarisation" => ("final polarisation", (0.0, 1.0)),
        "late_polarisation" => ("polarisation, mean over the second half", (0.0, 1.0)),
        "final_heading_variance" => ("final heading variance (rad²)", (0.0, f64::INFINITY)),
        "cohesion" => ("final / initial RMS radius", (0.0, f64::INFINITY)),
        "fragments" => ("groups at the end", (1.0, f64::INFINITY)),
        "switches_per_agent_second" => ("switches per agent per second (1/s)", (0.0, f64::INFINITY)),
        "final_lambda2_union" => ("final λ₂(G∪)", (0.0, f64::INFINITY)),
        "attentional_work" => ("attentional work (s)", (0.0, f64::INFINITY)),
        "wall_seconds" => ("wall time (s)", (0.0, f64::INFINITY)),
        _ => ("", (f64::NEG_INFINITY, f64::INFINITY)),
    }
}

/// The measures of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measures {
    pub final_polarisation: f64,
    /// Mean over the ticks of the second half of the run.
    pub late_polarisation: f64,
    pub final_heading_variance: f64,
    /// Final over initial swarm radius (the RMS distance of the agents from their centroid).
    pub cohesion: f64,
    /// Connected components of the final proximity graph (agents within the proximity radius).
    pub fragments: u32,
    pub switches_per_agent_second: f64,
    pub final_lambda2_union: f64,
    pub attentional_work: f64,
    pub wall_seconds: f64,
}

/// The measures' names and values, in the order of the tables.
impl Measures {
    pub const NAMES: [&'static str; 9] = [
        "final_polarisation",
        "late_polarisation",
        "final_heading_variance",
        "cohesion",
        "fragments",
        "switches_per_agent_second",
        "final_lambda2_union",
        "attentional_work",
        "wall_seconds",
    ];

    #[must_use]
    pub fn values(&self) -> [f64; 9] {
        [
            self.final_polarisation,
            self.late_polarisation,
            self.final_heading_variance,
            self.cohesion,
            f64::from(self.fragments),
            self.switches_per_agent_second,
            self.final_lambda2_union,
            self.attentional_work,
            self.wall_seconds,
        ]
    }
}

/// RMS distance of the poses from their centroid.
#[must_use]
pub fn radius(poses: &[Pose]) -> f64 {
    if poses.is_empty() {
        return 0.0;
    }
    let n = poses.len() as f64;
    let (cx, cy) = (poses.iter().map(|p| p.x).sum::<f64>() / n, poses.iter().map(|p| p.y).sum::<f64>() / n);
    (poses.iter().map(|p| (p.x - cx).powi(2) + (p.y - cy).powi(2)).sum::<f64>() / n).sqrt()
}

/// Connected components of the graph joining agents closer than `r` (union–find).
#[must_use]
pub fn fragments(poses: &[Pose], r: f64) -> u32 {
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parent: Vec<usize> = (0..poses.len()).collect();
    for i in 0..poses.len() {
        for j in i + 1..poses.len() {
            if (poses[i].x - poses[j].x).hypot(poses[i].y - poses[j].y) < r {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a] = b;
            }
        }
    }
    let roots = (0..poses.len()).filter(|&i| root(&mut parent, i) == i).count();
    u32::try_from(roots).unwrap_or(u32::MAX)
}

/// Run `scenario` in process and measure it; with `dir`, also write its run directory exactly
/// as `stmr sim` does (the same recorder, so the same bytes).
pub fn run_one(scenario: &Scenario, dir: Option<&Path>, proximity: f64) -> Result<Measures, RunError> {
    let start = Instant::now();
    let mut recorder = dir.map(|d| Recorder::create(d, scenario, None, "stmr sim")).transpose()?;
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let mut tracker = Tracker::new(&ids, scenario.monitor.weights);
    let (mut first, mut last): (Option<Vec<Pose>>, Vec<Pose>) = (None, Vec::new());
    let (mut late_sum, mut late_n, mut switches) = (0.0, 0u64, 0u64);
    let mut last_row: Option<MetricsRow> = None;
    let half = scenario.duration / 2.0;
    let mut sim = Simulation::new(scenario);
    sim.run(|view| -> Result<(), RunError> {
        let row = match recorder.as_mut() {
            Some(r) => r.record(view.frame, view.t, view.commands, view.reports)?,
            None => tracker.observe(view.frame.tick, view.t, &view.frame.poses, view.reports),
        };
        if first.is_none() {
            first = Some(view.frame.poses.clone());
        }
        if view.t >= half {
            late_sum += row.polarisation;
            late_n += 1;
        }
        switches += view.reports.iter().filter(|r| r.stmd.is_some_and(|s| s.switched)).count() as u64;
        last.clone_from(&view.frame.poses);
        last_row = Some(row);
        Ok(())
    })?;
    let wall_seconds = start.elapsed().as_secs_f64();
    if let Some(r) = recorder {
        r.finish(scenario, wall_seconds, None)?;
    }
    let row = last_row.unwrap_or_default();
    let r0 = first.as_deref().map_or(0.0, radius);
    Ok(Measures {
        final_polarisation: row.polarisation,
        late_polarisation: if late_n > 0 { late_sum / late_n as f64 } else { f64::NAN },
        final_heading_variance: row.heading_variance,
        cohesion: if r0 > 0.0 { radius(&last) / r0 } else { f64::NAN },
        fragments: fragments(&last, proximity),
        switches_per_agent_second: switches as f64 / (f64::from(scenario.agents) * scenario.duration),
        final_lambda2_union: row.lambda2_union,
        attentional_work: row.attentional_work,
        wall_seconds,
    })
}

/// One finished run: its point, seed and measures (a line of `done.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    pub point: usize,
    pub seed: u64,
    pub values: Vec<(String, String)>,
    pub measures: Measures,
}

/// What a sweep is: checked against `sweep.json` on a rerun, so that a resumed sweep is the
/// same sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSpec {
    pub scenario: String,
    pub set: Vec<String>,
    pub grid: Vec<Axis>,
    pub seeds: Vec<u64>,
    pub seconds: Option<f64>,
    pub proximity: f64,
}

impl SweepSpec {
    /// The `--set` overrides of one point and seed's run.
    #[must_use]
    pub fn overrides(&self, point: &[(String, String)]) -> Vec<String> {
        let mut o = self.set.clone();
        o.extend(point.iter().map(|(k, v)| format!("{k}={v}")));
        if let Some(s) = self.seconds {
            o.push(format!("duration={s}"));
        }
        o
    }
}

/// Mean, sample standard deviation and 95 % interval (Student's t) of `xs` (non-finite values
/// left out).
#[must_use]
pub fn stats(xs: &[f64]) -> (f64, f64, f64, f64) {
    // Two-sided 97.5 % quantiles of Student's t for 1..=30 degrees of freedom; 1.96 beyond.
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, f64::NAN, f64::NAN, f64::NAN);
    }
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let t = T.get(n - 2).copied().unwrap_or(1.96);
    let h = t * sd / (n as f64).sqrt();
    (mean, sd, mean - h, mean + h)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io { path: path.to_path_buf(), source }
}

/// Why the outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Plot(#[from] stmr_monitor::plot::PlotError),
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_owned() }
}

/// The results of a finished sweep: `runs.csv`, `runs.json`, `points.csv`, `plots/` and
/// `summary.md`, from the rows of every run (sorted by point and seed, so the files do not
/// depend on the order runs finished in).
pub fn write_outputs(out: &Path, spec: &SweepSpec, rows: &[RunRow]) -> Result<(), SweepError> {
    let mut rows: Vec<&RunRow> = rows.iter().collect();
    rows.sort_by_key(|r| (r.point, r.seed));
    let keys: Vec<&str> = spec.grid.iter().map(|a| a.key.as_str()).collect();
    // runs.csv / runs.json
    let mut csv = String::new();
    let _ = writeln!(csv, "point,{},seed,{}", keys.join(","), Measures::NAMES.join(","));
    for r in &rows {
        let vals: Vec<String> = r.values.iter().map(|(_, v)| csv_field(v)).collect();
        let ms: Vec<String> = r.measures.values().iter().map(|m| format!("{m:?}")).collect();
        let _ = writeln!(csv, "{},{},{},{}", r.point, vals.join(","), r.seed, ms.join(","));
    }
    let p = out.join("runs.csv");
    std::fs::write(&p, csv).map_err(io(&p))?;
    let p = out.join("runs.json");
    std::fs::write(&p, serde_json::to_string_pretty(&rows)? + "\n").map_err(io(&p))?;
    // points.csv: per grid point and measure, mean, std, 95 % interval over its seeds.
    let mut by_point: BTreeMap<usize, Vec<&RunRow>> = BTreeMap::new();
    for r in &rows {
        by_point.entry(r.point).or_default().push(r);
    }
    let mut header = format!("point,{},runs", keys.join(","));
    for m in Measures::NAMES {
        let _ = write!(header, ",{m}_mean,{m}_std,{m}_ci95_low,{m}_ci95_high");
    }
    let mut pcsv = header + "\n";
    let mut means: BTreeMap<usize, [f64; 9]> = BTreeMap::new();
    let mut intervals: BTreeMap<usize, [(f64, f64); 9]> = BTreeMap::new();
    for (point, runs) in &by_point {
        let vals: Vec<String> = runs[0].values.iter().map(|(_, v)| csv_field(v)).collect();
        let _ = write!(pcsv, "{point},{},{}", vals.join(","), runs.len());
        let mut m = [f64::NAN; 9];
        let mut ci = [(f64::NAN, f64::NAN); 9];
        for (i, _) in Measures::NAMES.iter().enumerate() {
            let xs: Vec<f64> = runs.iter().map(|r| r.measures.values()[i]).collect();
            let (mean, sd, lo, hi) = stats(&xs);
            let _ = write!(pcsv, ",{mean:?},{sd:?},{lo:?},{hi:?}");
            m[i] = mean;
            ci[i] = (lo, hi);
        }
        pcsv.push('\n');
        means.insert(*point, m);
        intervals.insert(*point, ci);
    }
    let p = out.join("points.csv");
    std::fs::write(&p, pcsv).map_err(io(&p))?;
    // Plots: lines with their 95 % interval over one axis, a heat map over two.
    let plots = out.join("plots");
    let mut figures = Vec::new();
    let shown = [
        "late_polarisation",
        "final_heading_variance",
        "cohesion",
        "fragments",
        "switches_per_agent_second",
        "final_lambda2_union",
    ];
    let pts = points(&spec.grid);
    match spec.grid.len() {
        1 => {
            let axis = &spec.grid[0];
            let xs: Vec<Option<f64>> = axis.values.iter().map(|v| v.parse::<f64>().ok()).collect();
            if xs.iter().all(Option::is_some) {
                let grid: Vec<f64> = xs.iter().map(|x| x.unwrap_or(f64::NAN)).collect();
                let log_x = stmr_monitor::plot::log_spaced(&grid);
                for name in shown {
                    let i = Measures::NAMES.iter().position(|n| *n == name).unwrap_or(0);
                    let (label, range) = measure_axis(name);
                    let points = (0..axis.values.len())
                        .map(|p| {
                            let mean = means.get(&p).map_or(f64::NAN, |m| m[i]);
                            let (lo, hi) = intervals.get(&p).map_or((f64::NAN, f64::NAN), |c| c[i]);
                            (grid[p], mean, lo, hi)
                        })
                        .collect();
                    let plot = stmr_monitor::plot::IntervalPlot {
                        title: format!(
                            "{} over {}: mean of {} seeds, grey: 95 % interval",
                            measure_name(name),
                            axis.key,
                            spec.seeds.len()
                        ),
                        x_label: if log_x { format!("{} (log scale)", axis.key) } else { axis.key.clone() },
                        y_label: label.to_owned(),
                        points,
                        range,
                        log_x,
                    };
                    stmr_monitor::plot::interval_plot(
                        &plot,
                        &plots.join(format!("{name}.png")),
                        &plots.join(format!("{name}.svg")),
                    )?;
                    figures.push(name);
                }
            }
        }
        2 => {
            let (ax, ay) = (&spec.grid[1], &spec.grid[0]);
            for name in shown {
                let i = Measures::NAMES.iter().position(|n| *n == name).unwrap_or(0);
                // Point index = iy · |x| + ix (the first axis varies slowest).
                let values: Vec<Vec<f64>> = (0..ay.values.len())
                    .map(|iy| {
                        (0..ax.values.len())
                            .map(|ix| means.get(&(iy * ax.values.len() + ix)).map_or(f64::NAN, |m| m[i]))
                            .collect()
                    })
                    .collect();
                let range = match name {
                    "late_polarisation" => Some((0.0, 1.0)),
                    _ => None,
                };
                let map = stmr_monitor::plot::HeatMap {
                    title: format!("{}: mean of {} seeds", measure_axis(name).0, spec.seeds.len()),
                    x_label: ax.key.clone(),
                    y_label: ay.key.clone(),
                    xs: ax.values.clone(),
                    ys: ay.values.clone(),
                    values,
                    range,
                };
                stmr_monitor::plot::heat_map(
                    &map,
                    &plots.join(format!("{name}.png")),
                    &plots.join(format!("{name}.svg")),
                )?;
                figures.push(name);
            }
        }
        _ => {}
    }
    // summary.md
    let mut md = format!(
        "# Sweep of {}\n\n{} grid points × {} seeds = {} runs{}. Proximity radius for `fragments`: {} m.\n\n",
        spec.scenario,
        pts.len(),
        spec.seeds.len(),
        rows.len(),
        spec.seconds.map_or(String::new(), |s| format!(", {s} s each")),
        spec.proximity
    );
    if !spec.set.is_empty() {
        let _ = writeln!(md, "Fixed: `{}`.\n", spec.set.join("`, `"));
    }
    let _ = writeln!(md, "Means over seeds (95 % interval in `points.csv`):\n");
    let _ = writeln!(
        md,
        "| {} | late polarisation | heading variance | cohesion | fragments | switches /agent/s | λ₂(G∪) |",
        keys.join(" | ")
    );
    let _ = writeln!(md, "|{}---|---|---|---|---|---|", "---|".repeat(keys.len()));
    for (point, m) in &means {
        let vals: Vec<&str> = pts.get(*point).map(|p| p.iter().map(|(_, v)| v.as_str()).collect()).unwrap_or_default();
        let _ = writeln!(
            md,
            "| {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.3} | {:.3} |",
            vals.join(" | "),
            m[1],
            m[2],
            m[3],
            m[4],
            m[5],
            m[6]
        );
    }
    md.push('\n');
    for name in figures {
        let _ = writeln!(md, "![{name}](plots/{name}.png)\n");
    }
    let p = out.join("summary.md");
    std::fs::write(&p, md).map_err(io(&p))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_parse_lists_and_ranges_with_exact_ends() {
        let a = parse_axis("controller.gain=0.1, 0.3,1").unwrap();
        assert_eq!(
            (a.key.as_str(), a.values.clone()),
            ("controller.gain", vec!["0.1".into(), "0.3".into(), "1".into()])
        );
        assert_eq!(
            parse_axis("speed=0.05:0.5:10").unwrap().values,
            ["0.05", "0.1", "0.15", "0.2", "0.25", "0.3", "0.35", "0.4", "0.45", "0.5"]
        );
        assert_eq!(parse_axis("agents=20:100:5").unwrap().values, ["20", "40", "60", "80", "100"]);
        let l = parse_axis("controller.gain=log:0.01:10:4").unwrap().values;
        assert_eq!(l, ["0.01", "0.1", "1", "10"]);
        assert_eq!(parse_axis("controller.kind=stmr-pursuit,vicsek").unwrap().values, ["stmr-pursuit", "vicsek"]);
    }

    #[test]
    fn bad_grids_and_seeds_say_what_is_wrong() {
        for (arg, words) in [
            ("gain", "KEY=VALUES"),
            ("=1,2", "scenario key"),
            ("a..b=1", "scenario key"),
            ("speed=", "no values"),
            ("speed=0.1,,0.2", "empty value"),
            ("speed=0.1:0.5", "FROM:TO:COUNT"),
            ("speed=0.1:x:3", "TO \"x\""),
            ("speed=0.1:0.5:1", "count"),
            ("speed=0.1:0.5:2.5", "count"),
            ("speed=log:0:1:3", "> 0"),
            ("speed=log:1:2", "log:FROM:TO:COUNT"),
            ("speed=0.1,0.1", "twice"),
            ("speed=nan:1:3", "finite"),
        ] {
            let e = parse_axis(arg).unwrap_err();
            assert!(e.to_string().starts_with(&format!("--grid {arg}: ")) && e.reason.contains(words), "{arg}: {e}");
        }
        assert_eq!(parse_seeds("1-4").unwrap(), [1, 2, 3, 4]);
        assert_eq!(parse_seeds("7").unwrap(), [7]);
        assert_eq!(parse_seeds("3,1").unwrap(), [3, 1]);
        for (arg, words) in [("4-1", "before"), ("x", "not a seed"), ("1,1", "twice"), ("1-", "not a seed")] {
            let e = parse_seeds(arg).unwrap_err();
            assert!(e.reason.contains(words), "{arg}: {e}");
        }
    }

    #[test]
    fn points_are_the_product_with_the_first_axis_slowest() {
        let axes = [parse_axis("a=1,2").unwrap(), parse_axis("b=x,y,z").unwrap()];
        let p = points(&axes);
        assert_eq!(p.len(), 6);
        assert_eq!(p[1], [("a".into(), "1".into()), ("b".into(), "y".into())]);
        assert_eq!(p[3], [("a".into(), "2".into()), ("b".into(), "x".into())]);
        assert_eq!(points(&[]), [Vec::<(String, String)>::new()]);
    }

    #[test]
    fn statistics_match_their_closed_forms() {
        let (m, sd, lo, hi) = stats(&[1.0, 2.0, 3.0, 4.0]);
        assert!((m - 2.5).abs() < 1e-12 && (sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        let h = 3.182 * sd / 2.0;
        assert!((lo - (m - h)).abs() < 1e-12 && (hi - (m + h)).abs() < 1e-12);
        assert!(stats(&[]).0.is_nan());
        let (m, sd, ..) = stats(&[5.0, f64::NAN]);
        assert!(m == 5.0 && sd.is_nan());
    }

    #[test]
    fn a_finished_run_reads_back_from_its_line_bit_for_bit() {
        // done.jsonl is how a resumed sweep knows its finished runs: a value off by one ulp
        // would make the resumed sweep's tables differ from an uninterrupted one's.
        let m = Measures {
            final_polarisation: 0.207_426_508_226_725_18,
            late_polarisation: 1.0 / 3.0,
            final_heading_variance: 1.979_726_144_902_480_6,
            cohesion: f64::MIN_POSITIVE,
            fragments: 3,
            switches_per_agent_second: 0.1 + 0.2,
            final_lambda2_union: 1e-300,
            attentional_work: 123_456.789_012_345_68,
            wall_seconds: 0.016_292_231,
        };
        let row = RunRow { point: 2, seed: 9, values: vec![("speed".into(), "0.1".into())], measures: m };
        let back: RunRow = serde_json::from_str(&serde_json::to_string(&row).unwrap()).unwrap();
        let bits = |r: &RunRow| r.measures.values().map(f64::to_bits);
        assert_eq!(bits(&back), bits(&row));
    }

    #[test]
    fn radius_and_fragments_of_known_layouts() {
        let p = |agent, x, y| Pose { agent, tick: 0, stamp: 0.0, x, y, theta: 0.0, v: 0.0, omega: 0.0 };
        // A unit square about (1, 1): every corner √2/2 from the centre.
        let sq = [p(0, 0.5, 0.5), p(1, 1.5, 0.5), p(2, 1.5, 1.5), p(3, 0.5, 1.5)];
        assert!((radius(&sq) - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
        assert_eq!(fragments(&sq, 1.01), 1);
        assert_eq!(fragments(&sq, 0.99), 4);
        // Two pairs far apart: two fragments; a chain links through its middle.
        let two = [p(0, 0.0, 0.0), p(1, 0.5, 0.0), p(2, 10.0, 0.0), p(3, 10.5, 0.0)];
        assert_eq!(fragments(&two, 1.0), 2);
        let chain = [p(0, 0.0, 0.0), p(1, 0.9, 0.0), p(2, 1.8, 0.0)];
        assert_eq!(fragments(&chain, 1.0), 1);
    }
}
