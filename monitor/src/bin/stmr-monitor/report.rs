//! `stmr-monitor report RUN_DIR`: everything recomputed from the run's `run.log` alone — the
//! metrics of every tick (the same `Tracker` the live monitor and the world use, so the result
//! equals the run's `metrics.csv` byte for byte), per-agent switching statistics, events and
//! drops — written as `metrics.csv`, `report.md` and PNG/SVG plots in `plots/` (and printed as
//! JSON with `--json`).

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use stmr_config::Scenario;
use stmr_config::scenario::{FlowAlgorithm, FlowForm, RenderModel};
use stmr_metrics::{MetricsRow, Tracker};
use stmr_monitor::plot::{LinePlot, PlotError, Series, Trajectory, line_plot, step_plot, trajectory_plot};
use stmr_proto::{AgentId, EdgeWeight};
use stmr_rundir::metrics_csv::MetricsWriter;
use stmr_rundir::runlog::{LogError, Record, read_log};

#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A run directory (it holds `run.log`).
    run_dir: PathBuf,
    /// Where to write the report [default: RUN_DIR/report/]. A report there is not replaced
    /// without --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace an earlier report in --out: only a report's own files are removed, and a
    /// directory holding anything else is refused.
    #[arg(long)]
    force: bool,
    /// Print the report's summary as JSON.
    #[arg(long)]
    json: bool,
    /// The agent whose switching signal is detailed.
    #[arg(long, default_value_t = 0)]
    agent: AgentId,
    /// Which weight of the attention edges the graphs (λ₂, G∪, attentional work) use:
    /// `coupling` (the laws' coupling coefficients) or `feedback` (the magnitude of the term
    /// each agent took from each neighbour) [default: the run's `[monitor] weights`].
    #[arg(long, value_name = "WEIGHTS")]
    weights: Option<EdgeWeight>,
}

/// Exit code of a report made from a damaged log (everything before the damage is reported).
const DAMAGED: u8 = 3;

pub fn main(args: &ReportArgs) -> ExitCode {
    match report(args) {
        Ok(None) => ExitCode::SUCCESS,
        Ok(Some(e)) => {
            eprintln!(
                "stmr-monitor: {}: damaged at {e}; the report covers everything before that record",
                args.run_dir.join("run.log").display()
            );
            ExitCode::from(DAMAGED)
        }
        Err(e) => {
            eprintln!("stmr-monitor: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

pub(crate) struct Recomputed {
    pub(crate) scenario: Scenario,
    pub(crate) rows: Vec<MetricsRow>,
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
pub(crate) fn recompute(
    records: Vec<Record>,
    agent: AgentId,
    weights: Option<EdgeWeight>,
) -> anyhow::Result<Recomputed> {
    let mut it = records.into_iter();
    let Some(Record::Header { scenario, .. }) = it.next() else { anyhow::bail!("run.log has no header record") };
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
            Record::Header { .. } => anyhow::bail!("a second header record"),
        }
    }
    Ok(out)
}

fn report(args: &ReportArgs) -> anyhow::Result<Option<LogError>> {
    let path = args.run_dir.join("run.log");
    let file = File::open(&path).with_context(|| format!("opening {}", path.display()))?;
    let log = read_log(file).with_context(|| format!("reading {}", path.display()))?;
    let r = recompute(log.records, args.agent, args.weights)?;
    let out = args.out.clone().unwrap_or_else(|| args.run_dir.join("report"));
    let out = stmr_rundir::output::claim(&out, stmr_rundir::output::Layout::report(), args.force)?.dir;
    write_metrics(&out.join("metrics.csv"), &r.rows)?;
    let plots = plots(&r, args.agent, &out.join("plots")).context("drawing the plots")?;
    let mut md = markdown(&r, args, log.error.as_ref());
    md.push_str("\n## Plots\n\nEach as PNG and SVG in `plots/`.\n\n");
    for (name, title) in &plots {
        let _ = writeln!(md, "![{title}](plots/{name}.png)\n");
    }
    std::fs::write(out.join("report.md"), md).with_context(|| out.join("report.md").display().to_string())?;
    // A closed stdout (`| head`) is not an error of the report.
    let mut stdout = std::io::stdout();
    let _ = if args.json {
        writeln!(stdout, "{}", json(&r, log.error.as_ref()))
    } else {
        writeln!(stdout, "wrote {}/{{report.md,metrics.csv}} ({} ticks)", out.display(), r.rows.len())
    };
    Ok(log.error)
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
    save("trajectories", &format!("Trajectories — {name}"), Kind::Paths, None, Some(&trajectories))?;
    let headings: Vec<Series> = r
        .paths
        .iter()
        .enumerate()
        .map(|(i, p)| Series { label: format!("agent {i}"), points: p.iter().map(|&(t, _, _, th)| (t, th)).collect() })
        .collect();
    save("headings", "Headings", Kind::Line, Some(&line("Heading of every agent", "heading θ (rad)", headings)), None)?;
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

fn write_metrics(path: &Path, rows: &[MetricsRow]) -> anyhow::Result<()> {
    let file = File::create(path).with_context(|| path.display().to_string())?;
    let mut w = MetricsWriter::new(BufWriter::new(file)).with_context(|| path.display().to_string())?;
    for row in rows {
        w.write_row(row).with_context(|| path.display().to_string())?;
    }
    w.finish().with_context(|| path.display().to_string())?;
    Ok(())
}

fn markdown(r: &Recomputed, args: &ReportArgs, damage: Option<&LogError>) -> String {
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
        let _ = writeln!(md, "- tick {tick}: agent {agent} {kind} ({detail})");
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
        .map(|(tick, agent, kind, detail)| json!({"tick": tick, "agent": agent, "kind": kind, "detail": detail}))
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
