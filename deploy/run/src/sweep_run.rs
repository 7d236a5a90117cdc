//! Running a sweep (`stmr sweep`): validate every point first, then run what is not done yet on
//! `jobs` threads, appending each finished run to `OUT/done.jsonl` (so an interruption or a crash
//! loses only the runs in progress), and write the tables and figures once all are done.

use std::collections::BTreeSet;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use stmr_config::Scenario;
use stmr_config::cli::LoadError;
use stmr_rundir::output::{self, OutputError};

use crate::simulate::RunError;
use crate::sweep::{MAX_POINTS, RunRow, SweepError, SweepSpec, points, run_one, write_outputs};

/// A sweep as asked for.
#[derive(Debug, Clone)]
pub struct SweepRequest {
    pub spec: SweepSpec,
    pub out: PathBuf,
    /// Keep every run's directory (`OUT/runs/p<point>-s<seed>/`).
    pub keep_runs: bool,
    /// Runs at once (at least 1).
    pub jobs: usize,
    /// Start afresh in an `out` that holds another sweep.
    pub force: bool,
}

/// How a sweep ended.
#[derive(Debug)]
pub enum SweepOutcome {
    /// Every run done and the results written.
    Done { runs: usize, points: usize, run_seconds: f64 },
    /// Stopped by the interrupt flag: `done` of `total` runs are kept in `log`.
    Interrupted { done: usize, total: usize, log: PathBuf },
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepRunError {
    #[error("the grid has {0} points, more than {MAX_POINTS}")]
    TooManyPoints(usize),
    #[error("grid point {point} ({at}): {source}")]
    Point { point: usize, at: String, source: LoadError },
    #[error("{} holds another sweep ({}): give another --out, or --force to start afresh there", .out.display(), .spec.display())]
    Another { out: PathBuf, spec: PathBuf },
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("run of point {point}, seed {seed}: {source}")]
    Run { point: usize, seed: u64, source: RunError },
    #[error("run of point {point}, seed {seed}: {source}")]
    RunDir { point: usize, seed: u64, source: OutputError },
    #[error("{}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Results(#[from] SweepError),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepRunError + '_ {
    move |source| SweepRunError::Io { path: path.to_path_buf(), source }
}

/// Every point's scenario, so that a bad value stops the sweep before any run.
fn scenarios(spec: &SweepSpec, pts: &[Vec<(String, String)>]) -> Result<Vec<Scenario>, SweepRunError> {
    pts.iter()
        .enumerate()
        .map(|(i, p)| {
            stmr_config::cli::load(Some(&spec.scenario), &spec.overrides(p), None).map_err(|source| {
                let at: Vec<String> = p.iter().map(|(k, v)| format!("{k}={v}")).collect();
                SweepRunError::Point { point: i, at: at.join(", "), source }
            })
        })
        .collect()
}

/// Run the sweep. `started(done, todo)` is called once the runs already done are known,
/// `finished()` after each run; `interrupted` stops it between runs (those in progress finish
/// and are kept).
pub fn run(
    req: &SweepRequest,
    interrupted: &AtomicBool,
    started: impl FnOnce(usize, usize),
    finished: impl Fn() + Sync,
) -> Result<SweepOutcome, SweepRunError> {
    let spec = &req.spec;
    let pts = points(&spec.grid);
    if pts.len() > MAX_POINTS {
        return Err(SweepRunError::TooManyPoints(pts.len()));
    }
    let scenarios = scenarios(spec, &pts)?;
    // The output directory: this sweep's, resumed, or a fresh one.
    let spec_path = req.out.join("sweep.json");
    let done_path = req.out.join("done.jsonl");
    let same = std::fs::read_to_string(&spec_path)
        .is_ok_and(|old| serde_json::from_str::<SweepSpec>(&old).is_ok_and(|o| o == *spec));
    if !same {
        output::claim(&req.out, output::Layout::sweep(), req.force).map_err(|e| match e {
            OutputError::Taken(..) => SweepRunError::Another { out: req.out.clone(), spec: spec_path.clone() },
            e => e.into(),
        })?;
    }
    let spec_json = serde_json::to_string_pretty(spec).map_err(SweepError::from)?;
    std::fs::write(&spec_path, spec_json + "\n").map_err(io(&spec_path))?;
    let mut rows: Vec<RunRow> = Vec::new();
    if let Ok(text) = std::fs::read_to_string(&done_path) {
        // A line cut short by a kill is only a run to do again.
        rows.extend(text.lines().filter_map(|l| serde_json::from_str::<RunRow>(l).ok()));
    }
    let done: BTreeSet<(usize, u64)> = rows.iter().map(|r| (r.point, r.seed)).collect();
    let todo: Vec<(usize, u64)> =
        (0..pts.len()).flat_map(|p| spec.seeds.iter().map(move |&s| (p, s))).filter(|k| !done.contains(k)).collect();
    let total = pts.len() * spec.seeds.len();
    started(done.len(), todo.len());
    let mut log = std::fs::OpenOptions::new().create(true).append(true).open(&done_path).map_err(io(&done_path))?;
    let next = AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel::<Result<RunRow, SweepRunError>>();
    let failure: Result<(), SweepRunError> = std::thread::scope(|scope| {
        for _ in 0..req.jobs.max(1).min(todo.len().max(1)) {
            let tx = tx.clone();
            let (todo, next, scenarios, pts) = (&todo, &next, &scenarios, &pts);
            scope.spawn(move || {
                loop {
                    if interrupted.load(Ordering::Relaxed) {
                        return;
                    }
                    let Some(&(point, seed)) = todo.get(next.fetch_add(1, Ordering::Relaxed)) else { return };
                    let mut scenario = scenarios[point].clone();
                    scenario.seed = seed;
                    let r = one(req, &scenario, point, seed).map(|measures| RunRow {
                        point,
                        seed,
                        values: pts[point].clone(),
                        measures,
                    });
                    let failed = r.is_err();
                    if tx.send(r).is_err() || failed {
                        interrupted.store(true, Ordering::Relaxed);
                        return;
                    }
                }
            });
        }
        drop(tx);
        for r in rx {
            let row = r?;
            let line = serde_json::to_string(&row).map_err(SweepError::from)?;
            writeln!(log, "{line}").and_then(|()| log.flush()).map_err(io(&done_path))?;
            rows.push(row);
            finished();
        }
        Ok(())
    });
    failure?;
    if rows.len() < total {
        return Ok(SweepOutcome::Interrupted { done: rows.len(), total, log: done_path });
    }
    write_outputs(&req.out, spec, &rows)?;
    let run_seconds = rows.iter().map(|r| r.measures.wall_seconds).sum();
    Ok(SweepOutcome::Done { runs: total, points: pts.len(), run_seconds })
}

/// One run of the sweep; with `keep_runs`, into its own run directory (what a killed run left
/// there is replaced; anything not a run's stops the sweep).
fn one(
    req: &SweepRequest,
    scenario: &Scenario,
    point: usize,
    seed: u64,
) -> Result<crate::sweep::Measures, SweepRunError> {
    let dir = req.keep_runs.then(|| req.out.join("runs").join(format!("p{point}-s{seed}")));
    if let Some(d) = &dir {
        output::claim(d, output::Layout::run(), true).map_err(|source| SweepRunError::RunDir {
            point,
            seed,
            source,
        })?;
    }
    run_one(scenario, dir.as_deref(), req.spec.proximity).map_err(|source| SweepRunError::Run { point, seed, source })
}
