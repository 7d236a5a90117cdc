//! `stmr paper`: every set-up of the paper (SPEC §7) run in process, the paper's figures redrawn
//! from the runs, and the claims table (`claims.md`, `claims.json`).
//!
//! Output directory layout:
//! - `paper.md`: the figures and the claims table in one page, then "where the claims hold"
//!   (directional consensus over the pursuit gain × the initial heading spread and over the
//!   dwell bound × the speed, bounded states over the gain × N: [`regions`]);
//! - `figures/<fig>.png|svg`: one per paper figure;
//! - `claims.md`, `claims.json`;
//! - `runs/<set-up>/<run>/`: every run's directory (as `stmr sim` writes it), so any run can be
//!   re-reported with `stmr-monitor report`.

mod camera;
pub mod claims;
mod figures;
pub mod measure;
mod regions;
pub mod setups;
mod sources;
pub mod stats;
mod verdicts;

use std::path::{Path, PathBuf};
use std::time::Instant;

use stmr_config::Scenario;
use stmr_config::scenario::ControllerKind;
use stmr_metrics::{MetricsRow, Tracker};
use stmr_monitor::plot::PlotError;
use stmr_proto::{AgentId, AttentionReport, EdgeWeight, Pose};

use claims::ClaimsTable;
use setups::{COMPARED, Suite};
use stmr_config::cli::LoadError;
use stmr_run::sim::Simulation;
use stmr_run::simulate::{Recorder, RunDirError, RunError};
use stmr_run::sweep::{Measures, run_one};

/// Why the suite failed.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    #[error(transparent)]
    Scenario(#[from] LoadError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("writing {path}: {source}")]
    Io { path: String, source: std::io::Error },
}

impl From<RunDirError> for PaperError {
    fn from(e: RunDirError) -> Self {
        Self::Run(RunError::Dir(e))
    }
}

/// What `stmr paper` produced.
#[derive(Debug)]
pub struct PaperOutput {
    pub table: ClaimsTable,
    /// The figure files (PNG), in paper order.
    pub figures: Vec<PathBuf>,
    pub runs: usize,
    pub wall_seconds: f64,
}

/// One run, as the claims and figures need it.
#[derive(Debug, Clone)]
pub struct RunData {
    pub scenario: Scenario,
    /// Time of every tick (s).
    pub t: Vec<f64>,
    /// Every tick's poses, in id order (every agent is present in an in-process run).
    pub poses: Vec<Vec<Pose>>,
    /// Every tick's tracked target of every agent (STMD controllers).
    pub targets: Vec<Vec<Option<AgentId>>>,
    /// The monitor's metrics of every tick, as the run recorded them (its `[monitor] weights`).
    pub metrics: Vec<MetricsRow>,
    /// The same with the graphs under the other edge weighting.
    pub other: Vec<MetricsRow>,
    /// Every tick's number of agents with an attention edge of positive weight (either way),
    /// under each weighting ([`EdgeWeight::ALL`] order).
    pub interacting: [Vec<u32>; 2],
}

impl RunData {
    /// Positions of every agent at tick `k`.
    #[must_use]
    pub fn positions(&self, k: usize) -> Vec<(f64, f64)> {
        self.poses.get(k).map(|ps| ps.iter().map(|p| (p.x, p.y)).collect()).unwrap_or_default()
    }

    /// Positions at the last tick.
    #[must_use]
    pub fn final_positions(&self) -> Vec<(f64, f64)> {
        self.positions(self.poses.len().saturating_sub(1))
    }

    /// Agent `i`'s path.
    #[must_use]
    pub fn path(&self, i: usize) -> Vec<(f64, f64)> {
        self.poses.iter().filter_map(|ps| ps.get(i).map(|p| (p.x, p.y))).collect()
    }

    /// Agent `i`'s headings (wrapped).
    #[must_use]
    pub fn headings(&self, i: usize) -> Vec<f64> {
        self.poses.iter().filter_map(|ps| ps.get(i).map(|p| p.theta)).collect()
    }

    /// Agent `i`'s switching signal.
    #[must_use]
    pub fn signal(&self, i: usize) -> Vec<Option<AgentId>> {
        self.targets.iter().map(|ts| ts.get(i).copied().flatten()).collect()
    }

    #[must_use]
    pub fn agents(&self) -> usize {
        self.scenario.agents as usize
    }

    /// The metrics of every tick with the graphs weighted by `w`.
    #[must_use]
    pub fn under(&self, w: EdgeWeight) -> &[MetricsRow] {
        if w == self.scenario.monitor.weights { &self.metrics } else { &self.other }
    }

    /// Every tick's number of agents interacting under `w` (an edge of positive weight).
    #[must_use]
    pub fn interacting(&self, w: EdgeWeight) -> &[u32] {
        &self.interacting[weight_index(w)]
    }

    /// The metrics of the first and of the last tick.
    #[must_use]
    pub fn first_last(&self) -> (MetricsRow, MetricsRow) {
        let first = self.metrics.first().copied().unwrap_or_default();
        (first, self.metrics.last().copied().unwrap_or(first))
    }
}

/// Run `scenario` in process, writing its run directory `dir`, and keep what the paper needs.
pub fn simulate(scenario: &Scenario, dir: &Path) -> Result<RunData, PaperError> {
    let start = Instant::now();
    let mut recorder = Recorder::create(dir, scenario, None, "stmr paper")?;
    let mut data = RunData {
        scenario: scenario.clone(),
        t: Vec::new(),
        poses: Vec::new(),
        targets: Vec::new(),
        metrics: Vec::new(),
        other: Vec::new(),
        interacting: [Vec::new(), Vec::new()],
    };
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let other_weights = match scenario.monitor.weights {
        EdgeWeight::Coupling => EdgeWeight::Feedback,
        EdgeWeight::Feedback => EdgeWeight::Coupling,
    };
    let mut other = Tracker::new(&ids, other_weights);
    Simulation::new(scenario).run(|view| -> Result<(), RunError> {
        let row = recorder.record(view.frame, view.t, view.commands, view.reports)?;
        data.t.push(view.t);
        data.poses.push(view.frame.poses.clone());
        data.targets.push((0..scenario.agents).map(|id| view.target(id)).collect());
        data.metrics.push(row);
        data.other.push(other.observe(view.frame.tick, view.t, &view.frame.poses, view.reports));
        for w in EdgeWeight::ALL {
            data.interacting[weight_index(w)].push(interacting(scenario.agents, view.reports, w));
        }
        Ok(())
    })?;
    recorder.finish(scenario, start.elapsed().as_secs_f64(), None)?;
    Ok(data)
}

fn weight_index(w: EdgeWeight) -> usize {
    match w {
        EdgeWeight::Coupling => 0,
        EdgeWeight::Feedback => 1,
    }
}

/// How many of `agents` agents have an attention edge of positive weight under `w`, reported
/// by them or by another agent.
fn interacting(agents: u32, reports: &[AttentionReport], w: EdgeWeight) -> u32 {
    let mut touched = vec![false; agents as usize];
    for r in reports {
        for e in r.edges.iter().filter(|e| e.weight_under(w) > 0.0 && e.neighbour != r.agent) {
            for a in [r.agent, e.neighbour] {
                if let Some(t) = touched.get_mut(a as usize) {
                    *t = true;
                }
            }
        }
    }
    touched.iter().map(|&t| u32::from(t)).sum()
}

/// All runs of the suite.
#[derive(Debug)]
pub struct Runs {
    pub suite: Suite,
    /// Figs. sim1a/b: per seed, dwell on.
    pub dwell: Vec<RunData>,
    /// Fig. sim1c: per seed, no dwell.
    pub nodwell: Vec<RunData>,
    /// The same two with the flow of Eq. 2 as printed.
    pub dwell_printed: Vec<RunData>,
    pub nodwell_printed: Vec<RunData>,
    /// The bi-agent stability runs: (K, run), per [`setups::BI_AGENT_GAINS`].
    pub bi_agent: Vec<(f64, RunData)>,
    /// The ε / μ(k) trade-off: (N̄ₐ, measures per seed), per [`setups::TRADE_OFF`].
    pub trade_off: Vec<(f64, Vec<Measures>)>,
    /// Scalability: (N, measures per seed), per [`Suite::sizes`].
    pub scale: Vec<(u32, Vec<Measures>)>,
    /// Fig. comp_a, per controller of [`COMPARED`].
    pub comp_a: Vec<RunData>,
    /// Fig. compare, per controller of [`COMPARED`].
    pub compare: Vec<RunData>,
    /// Figs. connectivity(2), per controller of [`COMPARED`].
    pub connectivity: Vec<RunData>,
    /// Turtlebot trials: pursuit, camouflage.
    pub pursuit: Vec<RunData>,
    pub camouflage: Vec<RunData>,
    /// The same with camera perception (flow measured on rendered images).
    pub pursuit_camera: Vec<RunData>,
    pub camouflage_camera: Vec<RunData>,
}

impl Runs {
    fn count(&self) -> usize {
        [
            &self.dwell,
            &self.nodwell,
            &self.dwell_printed,
            &self.nodwell_printed,
            &self.comp_a,
            &self.compare,
            &self.connectivity,
            &self.pursuit,
            &self.camouflage,
            &self.pursuit_camera,
            &self.camouflage_camera,
        ]
        .iter()
        .map(|v| v.len())
        .sum::<usize>()
            + self.bi_agent.len()
            + self.trade_off.iter().map(|(_, m)| m.len()).sum::<usize>()
            + self.scale.iter().map(|(_, m)| m.len()).sum::<usize>()
    }
}

/// Every run of the suite, each written under `out/runs/`; `progress` hears of each run.
pub fn run_all(suite: Suite, out: &Path, mut progress: impl FnMut(&str)) -> Result<Runs, PaperError> {
    let runs = out.join("runs");
    let mut go = |group: &str, s: Scenario| -> Result<RunData, PaperError> {
        progress(&format!("{group}: {} (seed {})", s.name, s.seed));
        simulate(&s, &runs.join(group).join(format!("{}-{}", s.name, s.seed)))
    };
    let mut dwell = Vec::new();
    let mut nodwell = Vec::new();
    let (mut dwell_printed, mut nodwell_printed) = (Vec::new(), Vec::new());
    for seed in suite.seeds() {
        dwell.push(go("sim1", suite.sim1(seed, true)?)?);
        nodwell.push(go("sim1", suite.sim1(seed, false)?)?);
        dwell_printed.push(go("sim1-printed", suite.sim1_printed(seed, true)?)?);
        nodwell_printed.push(go("sim1-printed", suite.sim1_printed(seed, false)?)?);
    }
    let mut bi_agent = Vec::new();
    for k in setups::BI_AGENT_GAINS {
        bi_agent.push((k, go("bi-agent", suite.bi_agent(k)?)?));
    }
    let mut comp_a = Vec::new();
    let mut compare = Vec::new();
    let mut connectivity = Vec::new();
    for kind in COMPARED {
        comp_a.push(go("comp_a", suite.comp_a(kind)?)?);
        compare.push(go("compare", suite.compare(kind)?)?);
        connectivity.push(go("connectivity", suite.connectivity(kind)?)?);
    }
    let (mut pursuit, mut camouflage) = (Vec::new(), Vec::new());
    let (mut pursuit_camera, mut camouflage_camera) = (Vec::new(), Vec::new());
    for trial in 0..suite.trials() {
        pursuit.push(go("turtlebot", suite.turtlebot(ControllerKind::StmrPursuit, trial)?)?);
        camouflage.push(go("turtlebot", suite.turtlebot(ControllerKind::StmrCamouflage, trial)?)?);
        pursuit_camera.push(go("turtlebot-camera", suite.turtlebot_camera(ControllerKind::StmrPursuit, trial)?)?);
        camouflage_camera.push(go("turtlebot-camera", suite.turtlebot_camera(ControllerKind::StmrCamouflage, trial)?)?);
    }
    let mut measure = |group: &str, s: Scenario| -> Result<Measures, PaperError> {
        progress(&format!("{group}: {} (seed {})", s.name, s.seed));
        Ok(run_one(&s, None, verdicts::GROUP_LINK)?)
    };
    let mut trade_off = Vec::new();
    for (mu, epsilon) in setups::TRADE_OFF {
        let runs = suite.seeds().into_iter().map(|seed| measure("trade-off", suite.trade_off(seed, mu, epsilon)?));
        let runs = runs.collect::<Result<Vec<_>, _>>()?;
        trade_off.push((mu.ln() / (1.0 - epsilon), runs));
    }
    let mut scale = Vec::new();
    for n in suite.sizes() {
        let runs = suite.sweep_seeds().into_iter().map(|seed| measure("scale", suite.scaled(seed, n)?));
        scale.push((n, runs.collect::<Result<Vec<_>, _>>()?));
    }
    Ok(Runs {
        suite,
        dwell,
        nodwell,
        dwell_printed,
        nodwell_printed,
        bi_agent,
        trade_off,
        scale,
        comp_a,
        compare,
        connectivity,
        pursuit,
        camouflage,
        pursuit_camera,
        camouflage_camera,
    })
}

/// The whole suite: runs, figures, claims, `paper.md`.
pub fn paper(quick: bool, out: &Path, progress: impl FnMut(&str)) -> Result<PaperOutput, PaperError> {
    let start = Instant::now();
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| PaperError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut progress = progress;
    let runs = run_all(Suite { quick }, out, &mut progress)?;
    let mut figures = figures::draw_all(&runs, &out.join("figures"))?;
    let table = ClaimsTable::new(quick, verdicts::all(&runs));
    let regions = regions::regions(quick, &mut progress)?;
    let region_figures = regions.iter().map(|r| r.figure(&out.join("figures"))).collect::<Result<Vec<_>, _>>()?;
    let camera_figure = camera::figure(&runs, &out.join("figures"))?;
    let camera_md = camera::markdown(&camera::agreement(&runs), quick, "figures/camera-flow.png");
    let where_md = regions::markdown(&regions) + &camera_md;
    let claims_md = out.join("claims.md");
    std::fs::write(&claims_md, table.markdown() + &where_md).map_err(io(&claims_md))?;
    let claims_json = out.join("claims.json");
    let json = serde_json::to_string_pretty(&table)
        .map_err(|e| PaperError::Io { path: claims_json.display().to_string(), source: std::io::Error::other(e) })?;
    std::fs::write(&claims_json, json + "\n").map_err(io(&claims_json))?;
    let page = out.join("paper.md");
    std::fs::write(&page, figures::page(&figures, &table, out) + &where_md).map_err(io(&page))?;
    figures.extend(region_figures);
    figures.extend(camera_figure);
    Ok(PaperOutput { table, figures, runs: runs.count(), wall_seconds: start.elapsed().as_secs_f64() })
}
