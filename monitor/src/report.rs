//! A report of a recorded run (`stmr-monitor report RUN_DIR`, and `stmr sim`/`stmr up` after a
//! run): everything recomputed from the run's `run.log` alone — the
//! metrics of every tick (the same `Tracker` the live monitor and the world use, so the result
//! equals the run's `metrics.csv` byte for byte), per-agent switching statistics, events and
//! drops — written as `metrics.csv`, `report.md` and PNG/SVG plots in `plots/` (and printed as
//! JSON with `--json`).

use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::plot::{LinePlot, PlotError, Series, Trajectory, line_plot, step_plot, trajectory_plot};
use stmr_config::Scenario;
use stmr_config::scenario::{FlowAlgorithm, FlowForm, RenderModel};
use stmr_metrics::{MetricsRow, Tracker};
use stmr_proto::{AgentId, EdgeWeight};
use stmr_rundir::metrics_csv::MetricsWriter;
use stmr_rundir::runlog::{LogError, Record, read_log};

/// What to report on and where.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// A run directory (it holds `run.log`).
    pub run_dir: PathBuf,
    /// Where to write the report [default: RUN_DIR/report/].
    pub out: Option<PathBuf>,
    /// The agent whose switching signal is detailed.
    pub agent: AgentId,
    /// The weight of the attention edges the graphs use (the run's own when `None`).
    pub weights: Option<EdgeWeight>,
    /// Replace an earlier report in `out` (the overwrite rule of `stmr_rundir::output`).
    pub force: bool,
}

/// A report written.
#[derive(Debug)]
pub struct Report {
    /// The directory it was written to.
    pub out: PathBuf,
    /// Ticks recomputed.
    pub ticks: usize,
    /// Where the log is damaged, if it is: the report covers the records before.
    pub damage: Option<LogError>,
    /// The report's summary as JSON (what `--json` prints).
    pub json: String,
}

/// Why a report (or a comparison, or an export) could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{what} {}: {source}", .path.display())]
    Io { what: &'static str, path: PathBuf, source: std::io::Error },
    #[error("{}: no header record", .0.display())]
    NoHeader(PathBuf),
    #[error("{}: a second header record", .0.display())]
    SecondHeader(PathBuf),
    #[error("drawing {what}: {source}")]
    Plot { what: String, source: PlotError },
    #[error(transparent)]
    Output(#[from] stmr_rundir::output::OutputError),
    #[error("{0}")]
    Other(String),
}

pub(crate) fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> ReportError + 'a {
    move |source| ReportError::Io { what, path: path.to_owned(), source }
}

/// A run's log, read: its records and where it is damaged, if it is.
pub fn read_run_log(dir: &Path) -> Result<stmr_rundir::runlog::Log, ReportError> {
    let path = dir.join("run.log");
    let file = File::open(&path).map_err(io("opening", &path))?;
    read_log(file).map_err(io("reading", &path))
}

/// The monitor's quantities of a recorded run, recomputed from its log.
#[derive(Debug)]
pub struct Recomputed {
    pub scenario: Scenario,
    pub rows: Vec<MetricsRow>,
    /// Per agent: (t, x, y, θ) of every tick.
    paths: Vec<Vec<(f64, f64, f64, f64)>>,
    /// Switches of `--agent` so far, per tick: (t, N_σ).
    switches: Vec<(f64, u64)>,
    tracker: Tracker,
    /// Tick at which the tracked target of `--agent` changed, with the new target.
    signal: Vec<(f64, Option<AgentId>)>,
    events: Vec<(u64, AgentId, String, String)>,
    /// (process, key/reason, count).
    drops: Vec<(String, String, u64)>,
    ended: bool,
}

/// The monitor's quantities of a recorded run, recomputed from its log, with the graphs weighted
/// by `weights` (the run's own weighting when `None`).
pub fn recompute(records: Vec<Record>, agent: AgentId, weights: Option<EdgeWeight>) -> Result<Recomputed, ReportError> {
    let mut it = records.into_iter();
    let Some(Record::Header { scenario, .. }) = it.next() else {
        return Err(ReportError::NoHeader(PathBuf::from("run.log")));
    };
    let scenario = *scenario;
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let mut out = Recomputed {
        tracker: Tracker::new(&ids, weights.unwrap_or(scenario.monitor.weights)),
        paths: vec![Vec::new(); scenario.agents as usize],
        scenario,
        rows: Vec::new(),
        switches: Vec::new(),
        signal: Vec::new(),
        events: Vec::new(),
        drops: Vec::new(),
        ended: false,
    };
    let mut last_target = None;
    let mut switched = 0u64;
    for r in it {
        match r {
            Record::Tick { t, frame, reports, .. } => {
                out.rows.push(out.tracker.observe(frame.tick, t, &frame.poses, &reports));
                for p in &frame.poses {
                    if let Some(path) = out.paths.get_mut(p.agent as usize) {
                        path.push((t, p.x, p.y, p.theta));
                    }
                }
                if reports.iter().any(|r| r.agent == agent && r.stmd.is_some_and(|s| s.switched)) {
                    switched += 1;
                }
                out.switches.push((t, switched));
                let target = reports.iter().find(|r| r.agent == agent).and_then(|r| r.stmd.and_then(|s| s.target));
                if out.signal.is_empty() || target != last_target {
                    out.signal.push((t, target));
                    last_target = target;
                }
            }
            Record::Event { tick, agent, kind, detail } => out.events.push((tick, agent, kind, detail)),
            Record::Drops { counts } => out.drops.extend(counts.into_iter().map(|(k, n)| ("world".to_owned(), k, n))),
            Record::ProcessDrops { process, counts } => {
                out.drops.extend(counts.into_iter().map(|(k, n)| (process.clone(), k, n)));
            }
            Record::End { .. } => out.ended = true,
            Record::Header { .. } => return Err(ReportError::SecondHeader(PathBuf::from("run.log"))),
        }
    }
    Ok(out)
}

/// Recompute everything of a recorded run from its `run.log` and write the report: `metrics.csv`,
/// `report.md` and the plots.
pub fn report(opts: &ReportOptions) -> Result<Report, ReportError> {
    let log = read_run_log(&opts.run_dir)?;
    let r = recompute(log.records, opts.agent, opts.weights)?;
    let out = opts.out.clone().unwrap_or_else(|| opts.run_dir.join("report"));
    let out = stmr_rundir::output::claim(&out, stmr_rundir::output::Layout::report(), opts.force)?.dir;
    write_metrics(&out.join("metrics.csv"), &r.rows)?;
    let plots = plots(&r, opts.agent, &out.join("plots"))
        .map_err(|source| ReportError::Plot { what: "the plots".to_owned(), source })?;
    let mut md = markdown(&r, opts, log.error.as_ref());
    md.push_str("\n## Plots\n\nEach as PNG and SVG in `plots/`.\n\n");
    for (name, title) in &plots {
        let _ = writeln!(md, "![{title}](plots/{name}.png)\n");
    }
    let md_path = out.join("report.md");
    std::fs::write(&md_path, md).map_err(io("writing", &md_path))?;
    Ok(Report { json: json(&r, log.error.as_ref()), ticks: r.rows.len(), damage: log.error, out })
}

/// Every plot of the report; returns (file stem, title) in order.
fn plots(r: &Recomputed, agent: AgentId, dir: &Path) -> Result<Vec<(String, String)>, PlotError> {
    let mut made = Vec::new();
    let mut save = |name: &str, title: &str, kind: Kind, plot: Option<&LinePlot>, paths: Option<&[Trajectory]>| {
        let (png, svg) = (dir.join(format!("{name}.png")), dir.join(format!("{name}.svg")));
        match (kind, plot, paths) {
            (Kind::Line, Some(p), _) => line_plot(p, &png, &svg)?,
            (Kind::Step, Some(p), _) => step_plot(p, &png, &svg)?,
            (Kind::Paths, _, Some(t)) => trajectory_plot(title, t, &png, &svg)?,
            _ => return Ok(()),
        }
        made.push((name.to_owned(), title.to_owned()));
        Ok::<(), PlotError>(())
    };
    let s = &r.scenario;
    let name = format!("{} (seed {})", s.name, s.seed);
    let series = |label: &str, f: &dyn Fn(&MetricsRow) -> f64| Series {
        label: label.to_owned(),
        points: r.rows.iter().map(|m| (m.t, f(m))).collect(),
    };
    let line = |title: &str, y: &str, series: Vec<Series>| LinePlot {
        title: format!("{title} — {name}"),
        x_label: "time (s)".to_owned(),
        y_label: y.to_owned(),
        series,
    };
    let trajectories: Vec<Trajectory> = r
        .paths
        .iter()
        .enumerate()
        .map(|(i, p)| Trajectory {
            label: format!("agent {i}"),
            points: p.iter().map(|&(_, x, y, _)| (x, y)).collect(),
            band: Vec::new(),
        })
        .collect();
    save("trajectories", &format!("Trajectories (○ start, ● end) — {name}"), Kind::Paths, None, Some(&trajectories))?;
    let headings: Vec<Series> = r
        .paths
        .iter()
        .enumerate()
        .map(|(i, p)| {
            // Unwrapped, as the paper's Fig. sim1b: a wrapped heading would jump across the plot at ±π.
            let theta = stmr_proto::unwrap_angles(&p.iter().map(|&(_, _, _, th)| th).collect::<Vec<_>>());
            Series { label: format!("agent {i}"), points: p.iter().map(|&(t, ..)| t).zip(theta).collect() }
        })
        .collect();
    save(
        "headings",
        "Headings",
        Kind::Line,
        Some(&line("Heading of every agent (unwrapped)", "heading θ, unwrapped (rad)", headings)),
        None,
    )?;
    let mut points: Vec<(f64, f64)> = r.signal.iter().filter_map(|&(t, tg)| tg.map(|x| (t, f64::from(x)))).collect();
    // Hold the last target until the end of the run.
    if let (Some(&(_, y)), Some(end)) = (points.last(), r.rows.last()) {
        points.push((end.t, y));
    }
    let signal = Series { label: format!("agent {agent}"), points };
    save(
        "switching",
        "Switching signal",
        Kind::Step,
        Some(&line(&format!("Switching signal of agent {agent}"), "tracked agent (id)", vec![signal])),
        None,
    )?;
    let t0 = r.rows.first().map_or(0.0, |m| m.t);
    // A gap (NaN) at every switch: the sawtooth's drops are not drawn as lines.
    let mut points = Vec::new();
    let mut last_n = 0;
    for &(t, n) in &r.switches {
        if n == 0 {
            continue;
        }
        if n != last_n && last_n > 0 {
            points.push((t, f64::NAN));
        }
        last_n = n;
        points.push((t, (t - t0) / n as f64));
    }
    let dwell = Series { label: format!("agent {agent}: (t − t0) / Nσ"), points };
    let bound = Series {
        label: "bound Na = ln μ / (λ − ε)".to_owned(),
        points: r.rows.iter().map(|m| (m.t, s.dwell.average_dwell_time())).collect(),
    };
    save(
        "dwell",
        "Average dwell time",
        Kind::Line,
        Some(&line(&format!("Average dwell time of agent {agent}"), "average dwell time (s)", vec![dwell, bound])),
        None,
    )?;
    let lambda = vec![series("λ₂(G)", &|m| m.lambda2), series("λ₂(G∪)", &|m| m.lambda2_union)];
    let title = format!("Algebraic connectivity ({} weights)", r.tracker.weights());
    save("lambda2", "Algebraic connectivity", Kind::Line, Some(&line(&title, "λ₂", lambda)), None)?;
    for (stem, title, y, f) in [
        (
            "attentional_work",
            "Attentional work",
            "W = ∫ λ₂(G∪) dt (s)",
            (|m: &MetricsRow| m.attentional_work) as fn(&MetricsRow) -> f64,
        ),
        ("polarisation", "Polarisation", "polarisation", |m| m.polarisation),
        ("mean_heading", "Mean heading", "mean heading (rad)", |m| m.mean_heading),
        ("heading_variance", "Heading variance", "heading variance (rad²)", |m| m.heading_variance),
    ] {
        save(stem, title, Kind::Line, Some(&line(title, y, vec![series(title, &f)])), None)?;
    }
    Ok(made)
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Line,
    Step,
    Paths,
}

fn write_metrics(path: &Path, rows: &[MetricsRow]) -> Result<(), ReportError> {
    let file = File::create(path).map_err(io("creating", path))?;
    let mut w = MetricsWriter::new(BufWriter::new(file)).map_err(io("writing", path))?;
    for row in rows {
        w.write_row(row).map_err(io("writing", path))?;
    }
    w.finish().map_err(io("writing", path))?;
    Ok(())
}

fn markdown(r: &Recomputed, args: &ReportOptions, damage: Option<&LogError>) -> String {
    let s = &r.scenario;
    let mut md = String::new();
    let _ = writeln!(md, "# Run report: {} (seed {})\n", s.name, s.seed);
    let _ = writeln!(md, "Recomputed from `{}`.", args.run_dir.join("run.log").display());
    match damage {
        Some(e) => {
            let _ = writeln!(md, "\n**The log is damaged at {e}.** Everything below covers the records before it.");
        }
        None if !r.ended => {
            let _ = writeln!(md, "\nThe log has no end record: the run did not finish normally.");
        }
        None => {}
    }
    let perception = match (s.render.model, s.render.flow) {
        (_, FlowForm::Image) => format!(
            "optic flow measured on {}-pixel camera lines at {} Hz by {}",
            s.camera.pixels,
            s.camera.rate,
            match s.camera.algorithm {
                FlowAlgorithm::Farneback => "Farnebäck",
                FlowAlgorithm::LucasKanade => "Lucas–Kanade",
            }
        ),
        (model, form) => {
            let form = if form == FlowForm::Printed { "Eq. 2 (as printed)" } else { "physical" };
            match model {
                RenderModel::Point => format!("{form} optic flow of point neighbours"),
                RenderModel::Disc => format!("{form} optic flow of discs on a {}-pixel ring", s.render.pixels),
            }
        }
    };
    let _ = writeln!(
        md,
        "\n{} agents, controller `{}`, {perception}, dt = {} s, {} ticks recorded. Graph edges weighted by {}.\n",
        s.agents,
        s.controller.kind.name(),
        s.dt,
        r.rows.len(),
        match r.tracker.weights() {
            EdgeWeight::Coupling => "the laws' coupling coefficients (`coupling`)",
            EdgeWeight::Feedback => "the magnitude of each neighbour's feedback term (`feedback`)",
        }
    );
    if let Some(m) = r.rows.last() {
        let _ = writeln!(md, "| final metric (t = {} s) | value |\n|---|---|", m.t);
        for (k, v) in [
            ("λ₂(G)", m.lambda2),
            ("λ₂(G∪)", m.lambda2_union),
            ("attentional work", m.attentional_work),
            ("polarisation", m.polarisation),
            ("mean heading (rad)", m.mean_heading),
            ("heading variance (rad²)", m.heading_variance),
            ("circular variance", m.circular_variance),
        ] {
            let _ = writeln!(md, "| {k} | {v:.6} |");
        }
    }
    let _ = writeln!(md, "\n## Switching (N̄ₐ = {:.3} s)\n", s.dwell.average_dwell_time());
    let _ = writeln!(md, "| agent | switches | average dwell time (s) | final target |\n|---|---|---|---|");
    for a in r.tracker.agent_summaries() {
        let dwell = a.average_dwell_time.map_or("—".to_owned(), |d| format!("{d:.3}"));
        let target = a.final_target.map_or("—".to_owned(), |t| t.to_string());
        let _ = writeln!(md, "| {} | {} | {dwell} | {target} |", a.agent, a.switches);
    }
    let _ = writeln!(md, "\nSwitching signal of agent {} (time → target):\n", args.agent);
    let signal: Vec<String> = r
        .signal
        .iter()
        .map(|(t, tg)| format!("{t:.2} s → {}", tg.map_or("none".to_owned(), |x| x.to_string())))
        .collect();
    let _ = writeln!(md, "{}", signal.join(", "));
    let _ = writeln!(md, "\n## Events\n");
    if r.events.is_empty() {
        let _ = writeln!(md, "None.");
    }
    for (tick, agent, kind, detail) in &r.events {
        let who = if *agent == stmr_rundir::NO_AGENT { "the run".to_owned() } else { format!("agent {agent}") };
        let _ = writeln!(md, "- tick {tick}: {who} {kind} ({detail})");
    }
    let _ = writeln!(md, "\n## Dropped inbound samples\n");
    if r.drops.is_empty() {
        let _ = writeln!(md, "None recorded.");
    }
    for (process, k, n) in &r.drops {
        let _ = writeln!(md, "- {process}: {k}: {n}");
    }
    md
}

fn json(r: &Recomputed, damage: Option<&LogError>) -> String {
    use serde_json::json;
    let last = r.rows.last();
    let agents = r.tracker.agent_summaries();
    let events: Vec<_> = r
        .events
        .iter()
        .map(|(tick, agent, kind, detail)| {
            let agent = (*agent != stmr_rundir::NO_AGENT).then_some(*agent);
            json!({"tick": tick, "agent": agent, "kind": kind, "detail": detail})
        })
        .collect();
    let value = json!({
        "scenario": r.scenario.name,
        "seed": r.scenario.seed,
        "ticks": r.rows.len(),
        "ended": r.ended,
        "weights": r.tracker.weights(),
        "damage": damage.map(|e| json!({"record": e.record, "offset": e.offset, "reason": e.reason})),
        "final_metrics": last.map(|m| json!({
            "tick": m.tick, "t": m.t, "lambda2": m.lambda2, "lambda2_union": m.lambda2_union,
            "attentional_work": m.attentional_work, "polarisation": m.polarisation, "mean_heading": m.mean_heading,
            "heading_variance": m.heading_variance, "circular_variance": m.circular_variance,
        })),
        "agents": agents,
        "events": events,
        "drops": r.drops.iter().map(|(p, k, n)| json!({"process": p, "key": k, "count": n})).collect::<Vec<_>>(),
    });
    serde_json::to_string_pretty(&value).unwrap_or_else(|e| format!("{{\"error\": {:?}}}", e.to_string()))
}
