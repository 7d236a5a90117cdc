//! `stmr bench --scale`: how one process's simulation grows with N.
//!
//! Each case is `stmr sim`'s work (the swarm, its run directory and the monitor's metrics) at N
//! agents with the scenario's density kept (the initial square's side scaled by √(N/N₀)), in a
//! child process of its own so that its peak memory is its own. The parent collects the cases,
//! fits the growth exponent and draws time per tick against N.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use stmr_config::Scenario;
use stmr_config::scenario::RenderModel;

use stmr_run::sim::Simulation;
use stmr_run::simulate::{Recorder, RunError};

/// One measured case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleCase {
    /// `disc` or `point`.
    pub model: String,
    pub agents: u32,
    /// Threads the agents were decided on.
    pub threads: usize,
    /// Ticks simulated (observed: one more).
    pub ticks: u64,
    /// Side of the initial square (m).
    pub side: f64,
    /// Wall time of the run (s), from the first decision to the last row written.
    pub wall_s: f64,
    /// CPU time of the process over the run (s, all threads).
    pub cpu_s: f64,
    /// Wall time per tick (ms).
    pub ms_per_tick: f64,
    /// Simulated seconds per wall second.
    pub realtime: f64,
    /// Writing a tick's rows and computing its metrics (λ₂ of G and G∪, the union, polarisation…),
    /// per tick (ms): mean and largest. It overlaps the next tick's decisions on more than one
    /// thread.
    pub record_ms_mean: f64,
    pub record_ms_max: f64,
    /// Peak resident memory of the process (MiB).
    pub peak_mib: f64,
}

/// The initial square's side that keeps `base`'s density at `agents` agents.
#[must_use]
pub fn scaled_side(base: &Scenario, agents: u32) -> f64 {
    base.initial.side * (f64::from(agents) / f64::from(base.agents)).sqrt()
}

/// Run one case in this process (the child's side): `scenario` already has its agents, side,
/// model and duration set; the run directory goes to `dir`.
///
/// # Errors
/// The run directory could not be written, or the run failed.
pub fn run_case(scenario: &Scenario, threads: usize, dir: &Path) -> Result<ScaleCase, RunError> {
    let cpu0 = process_cpu_s();
    let start = Instant::now();
    let mut recorder = Recorder::create(dir, scenario, None, "stmr bench --scale")?;
    let mut sim = Simulation::new(scenario).with_threads(threads)?;
    let threads = sim.threads();
    let (mut total, mut worst) = (0.0_f64, 0.0_f64);
    sim.run(|view| -> Result<(), RunError> {
        let t = Instant::now();
        recorder.record(view.frame, view.t, view.commands, view.reports)?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        total += ms;
        worst = worst.max(ms);
        Ok(())
    })?;
    recorder.finish(scenario, start.elapsed().as_secs_f64(), None)?;
    let wall_s = start.elapsed().as_secs_f64();
    let ticks = scenario.ticks();
    let observed = (ticks + 1) as f64;
    Ok(ScaleCase {
        model: model_name(scenario.render.model).to_owned(),
        agents: scenario.agents,
        threads,
        ticks,
        side: scenario.initial.side,
        wall_s,
        cpu_s: process_cpu_s() - cpu0,
        ms_per_tick: wall_s * 1e3 / observed,
        realtime: ticks as f64 * scenario.dt / wall_s,
        record_ms_mean: total / observed,
        record_ms_max: worst,
        peak_mib: peak_mib(),
    })
}

/// What `stmr bench --scale` measures: `models` × `agents`, each case run in a process of its
/// own (a child `exe bench --scale-case MODEL:N`) so that its memory and threads are its own.
#[derive(Debug, Clone)]
pub struct ScaleRequest {
    /// The `stmr` binary the cases run in.
    pub exe: std::path::PathBuf,
    /// The scenario (file or built-in name) the cases are made of.
    pub scenario: String,
    pub out: std::path::PathBuf,
    pub seconds: f64,
    pub threads: usize,
    pub models: Vec<String>,
    pub agents: Vec<u32>,
}

/// Why a case or the whole scale bench failed.
#[derive(Debug, thiserror::Error)]
pub enum ScaleRunError {
    #[error(transparent)]
    Scenario(#[from] stmr_config::cli::LoadError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Output(#[from] stmr_rundir::output::OutputError),
    #[error(transparent)]
    Outputs(#[from] ScaleError),
    #[error("the case {case}: {reason}")]
    Case { case: String, reason: String },
}

/// The scenario of one case: `base` at `agents`, at its density, for `seconds`, rendered as `model`.
pub fn case_scenario(scenario: &str, model: &str, agents: u32, seconds: f64) -> Result<Scenario, ScaleRunError> {
    let base = stmr_config::cli::load(Some(scenario), &[], None)?;
    let overrides = [
        format!("agents={agents}"),
        format!("render.model={model}"),
        format!("initial.side={}", scaled_side(&base, agents)),
        format!("duration={seconds}"),
    ];
    Ok(stmr_config::cli::load(Some(scenario), &overrides, None)?)
}

/// One case, in this process, in its own run directory under `parent` (removed afterwards).
pub fn run_case_in(parent: &Path, scenario: &Scenario, threads: usize) -> Result<ScaleCase, ScaleRunError> {
    use stmr_rundir::output::{Layout, claim};
    let name = format!("scale-{}-{}", model_name(scenario.render.model), scenario.agents);
    let claimed = claim(&parent.join(name), Layout::run(), true)?;
    let case = run_case(scenario, threads, &claimed.dir)?;
    claimed.abandon()?;
    Ok(case)
}

/// Every case of `req`, each in a child process; `on_case` is told each as it is measured.
/// Returns the cases and each model's growth exponent.
pub fn run_all(
    req: &ScaleRequest,
    mut on_case: impl FnMut(&ScaleCase),
) -> Result<(Vec<ScaleCase>, BTreeMap<String, f64>), ScaleRunError> {
    let base = stmr_config::cli::load(Some(&req.scenario), &[], None)?;
    let mut cases = Vec::new();
    for model in &req.models {
        for &n in &req.agents {
            let case = format!("{model}:{n}");
            let fail = |reason: String| ScaleRunError::Case { case: case.clone(), reason };
            let output = std::process::Command::new(&req.exe)
                .args(["bench", "--scenario", &req.scenario, "--out"])
                .arg(&req.out)
                .args(["--seconds", &req.seconds.to_string(), "--threads", &req.threads.to_string()])
                .args(["--scale-case", &case])
                .stderr(std::process::Stdio::inherit())
                .output()
                .map_err(|e| fail(format!("starting it: {e}")))?;
            if !output.status.success() {
                return Err(fail(format!("failed ({})", output.status)));
            }
            let line = String::from_utf8_lossy(&output.stdout);
            let c: ScaleCase =
                serde_json::from_str(line.trim()).map_err(|e| fail(format!("reading its result {line:?}: {e}")))?;
            on_case(&c);
            cases.push(c);
        }
    }
    let fits = write_outputs(&req.out, &base, req.seconds, &cases, &req.models)?;
    Ok((cases, fits))
}

/// Why the outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ScaleError {
    #[error(transparent)]
    Plot(#[from] stmr_monitor::plot::PlotError),
    #[error("writing {path}: {message}")]
    Write { path: String, message: String },
}

/// Fit each model's growth exponent (from N = 100 on) and write `scale.{csv,json,png,svg}` into
/// `out`: `base` is the scenario the cases were made of, `seconds` their simulated length, and
/// `models` the order of the plot's series. Returns the exponents by model.
///
/// # Errors
/// A file could not be written.
pub fn write_outputs(
    out: &Path,
    base: &Scenario,
    seconds: f64,
    cases: &[ScaleCase],
    models: &[String],
) -> Result<BTreeMap<String, f64>, ScaleError> {
    use stmr_monitor::plot::{LinePlot, Series, line_plot};
    let write = |name: &str, bytes: &[u8]| {
        let path = out.join(name);
        std::fs::write(&path, bytes)
            .map_err(|e| ScaleError::Write { path: path.display().to_string(), message: e.to_string() })
    };
    let mut fits = BTreeMap::new();
    let mut series = Vec::new();
    for model in models {
        let of: Vec<&ScaleCase> = cases.iter().filter(|c| &c.model == model).collect();
        if let Some(k) = growth_exponent(&of, 100) {
            fits.insert(model.clone(), k);
        }
        series.push(Series {
            label: format!("{model} model"),
            points: of.iter().map(|c| (f64::from(c.agents).log10(), c.ms_per_tick.log10())).collect(),
        });
    }
    let dt_ms = base.dt * 1e3;
    let (lo, hi) = cases
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(a, b), c| (a.min(f64::from(c.agents)), b.max(f64::from(c.agents))));
    for (label, ms) in [("real time (dt)", dt_ms), ("2× real time", dt_ms / 2.0)] {
        series
            .push(Series { label: label.to_owned(), points: vec![(lo.log10(), ms.log10()), (hi.log10(), ms.log10())] });
    }
    let threads = cases.iter().map(|c| c.threads).max().unwrap_or(1);
    let plot = LinePlot {
        title: format!("time per tick against N ({}, {threads} threads from N = 64)", base.name),
        x_label: "log₁₀ N".to_owned(),
        y_label: "log₁₀ wall time per tick (ms)".to_owned(),
        series,
    };
    line_plot(&plot, &out.join("scale.png"), &out.join("scale.svg"))?;
    let mut csv = csv::Writer::from_writer(Vec::new());
    for c in cases {
        csv.serialize(c).map_err(|e| ScaleError::Write { path: "scale.csv".into(), message: e.to_string() })?;
    }
    let csv = csv.into_inner().map_err(|e| ScaleError::Write { path: "scale.csv".into(), message: e.to_string() })?;
    write("scale.csv", &csv)?;
    let report = serde_json::json!({
        "machine": crate::bench::machine(),
        "cores": std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
        "scenario": base.name,
        "seconds": seconds,
        "cases": cases,
        "exponents_from_100": fits,
    });
    let text = serde_json::to_string_pretty(&report)
        .map_err(|e| ScaleError::Write { path: "scale.json".into(), message: e.to_string() })?;
    write("scale.json", format!("{text}\n").as_bytes())?;
    Ok(fits)
}

/// The name of a render model, as scenarios spell it.
#[must_use]
pub fn model_name(model: RenderModel) -> &'static str {
    match model {
        RenderModel::Disc => "disc",
        RenderModel::Point => "point",
    }
}

/// Least-squares slope of ln(ms per tick) against ln N over `cases` (of one model) with
/// N ≥ `from`: the cost grows as N^slope. `None` with fewer than two such cases.
#[must_use]
pub fn growth_exponent(cases: &[&ScaleCase], from: u32) -> Option<f64> {
    let pts: Vec<(f64, f64)> =
        cases.iter().filter(|c| c.agents >= from).map(|c| (f64::from(c.agents).ln(), c.ms_per_tick.ln())).collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// CPU time of this process so far (s): utime + stime of `/proc/self/stat`, 0 where unreadable.
fn process_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // Fields after the command name (which may hold spaces) start after the last ')'.
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name and state.
    let ticks = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / USER_HZ
}

/// The kernel's clock ticks per second in `/proc`, 100 on every Linux this runs on.
const USER_HZ: f64 = 100.0;

/// Peak resident memory of this process (MiB), from `VmHWM` of `/proc/self/status`.
fn peak_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        })
        .map_or(0.0, |kib| kib / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(agents: u32, ms: f64) -> ScaleCase {
        ScaleCase {
            model: "disc".into(),
            agents,
            threads: 1,
            ticks: 10,
            side: 1.0,
            wall_s: 1.0,
            cpu_s: 1.0,
            ms_per_tick: ms,
            realtime: 1.0,
            record_ms_mean: 0.0,
            record_ms_max: 0.0,
            peak_mib: 1.0,
        }
    }

    #[test]
    fn the_exponent_of_a_power_law_is_its_power() {
        let cases: Vec<ScaleCase> =
            [100, 300, 1000, 3000].iter().map(|&n| case(n, 0.002 * f64::from(n).powf(1.5))).collect();
        let refs: Vec<&ScaleCase> = cases.iter().collect();
        assert!((growth_exponent(&refs, 100).unwrap() - 1.5).abs() < 1e-12);
        assert_eq!(growth_exponent(&refs, 3000), None);
    }

    #[test]
    fn the_side_keeps_the_density() {
        let base = Scenario::from_toml_str("agents = 20\n[initial]\nside = 3.0\n", "x.toml").unwrap();
        let side = scaled_side(&base, 2000);
        assert!((2000.0 / (side * side) - 20.0 / 9.0).abs() < 1e-9);
    }
}
