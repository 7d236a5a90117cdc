//! Run directories: `trajectories.csv`, `metrics.csv` and `summary.json` of one run.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use stmr_agent::AgentError;
use stmr_monitor::MetricsRow;
use stmr_monitor::record::MetricsWriter;
use stmr_proto::{AgentId, Scenario};
use stmr_world::record::TrajectoryWriter;

use crate::sim::Simulation;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error("summary.json: {0}")]
    Json(#[from] serde_json::Error),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_owned(), source }
}

/// The swarm metrics at one tick, as written to `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    pub tick: u64,
    pub t: f64,
    pub lambda2: f64,
    pub lambda2_union: f64,
    pub attentional_work: f64,
    pub polarisation: f64,
    pub mean_heading: f64,
    pub heading_variance: f64,
    pub circular_variance: f64,
}

impl From<&MetricsRow> for Metrics {
    fn from(r: &MetricsRow) -> Self {
        Self {
            tick: r.tick,
            t: r.t,
            lambda2: r.lambda2,
            lambda2_union: r.lambda2_union,
            attentional_work: r.attentional_work,
            polarisation: r.polarisation,
            mean_heading: r.mean_heading,
            heading_variance: r.heading_variance,
            circular_variance: r.circular_variance,
        }
    }
}

/// Per-agent switching statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentSummary {
    pub agent: AgentId,
    pub switches: u64,
    /// (t − t₀) / N_σ (s); null with no switch.
    pub average_dwell_time: Option<f64>,
    pub final_target: Option<AgentId>,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The scenario as run, every default resolved.
    pub scenario: Scenario,
    pub seed: u64,
    pub n: u32,
    /// Steps taken; ticks 0..=ticks are recorded.
    pub ticks: u64,
    pub dt: f64,
    /// N_a the dwell gate enforced (s).
    pub average_dwell_time_bound: f64,
    pub total_switches: u64,
    pub agents: Vec<AgentSummary>,
    pub final_metrics: Metrics,
    pub wall_seconds: f64,
}

/// Where a run writes by default: `runs/<scenario>-<seed>/`.
#[must_use]
pub fn default_dir(scenario: &Scenario) -> PathBuf {
    PathBuf::from("runs").join(format!("{}-{}", scenario.name, scenario.seed))
}

/// Run `scenario` in process and write its run directory `dir`. `progress(tick)` is called after
/// every tick.
pub fn simulate_to_dir(scenario: &Scenario, dir: &Path, mut progress: impl FnMut(u64)) -> Result<Summary, RunError> {
    let start = Instant::now();
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let tpath = dir.join("trajectories.csv");
    let mpath = dir.join("metrics.csv");
    let mut traj =
        TrajectoryWriter::new(BufWriter::new(File::create(&tpath).map_err(io(&tpath))?)).map_err(io(&tpath))?;
    let mut metrics =
        MetricsWriter::new(BufWriter::new(File::create(&mpath).map_err(io(&mpath))?)).map_err(io(&mpath))?;
    let mut sim = Simulation::new(scenario);
    let last = sim.run(|view| -> Result<(), RunError> {
        traj.write_tick(view.frame, view.t, |id| view.target(id)).map_err(io(&tpath))?;
        metrics.write_row(view.metrics).map_err(io(&mpath))?;
        progress(view.frame.tick);
        Ok(())
    })?;
    traj.finish().map_err(io(&tpath))?;
    metrics.finish().map_err(io(&mpath))?;
    let agents: Vec<AgentSummary> = sim
        .tracker()
        .agent_stats()
        .into_iter()
        .map(|a| AgentSummary {
            agent: a.agent,
            switches: a.switches,
            average_dwell_time: a.average_dwell_time,
            final_target: a.target,
        })
        .collect();
    let final_metrics = Metrics::from(&last);
    let summary = Summary {
        scenario: scenario.clone(),
        seed: scenario.seed,
        n: scenario.agents,
        ticks: sim.ticks(),
        dt: scenario.dt,
        average_dwell_time_bound: scenario.dwell.average_dwell_time(),
        total_switches: agents.iter().map(|a| a.switches).sum(),
        agents,
        final_metrics,
        wall_seconds: start.elapsed().as_secs_f64(),
    };
    let spath = dir.join("summary.json");
    let mut f = BufWriter::new(File::create(&spath).map_err(io(&spath))?);
    serde_json::to_writer_pretty(&mut f, &summary)?;
    std::io::Write::write_all(&mut f, b"\n").map_err(io(&spath))?;
    std::io::Write::flush(&mut f).map_err(io(&spath))?;
    Ok(summary)
}
