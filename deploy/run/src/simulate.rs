//! `stmr sim`'s run directories, written by the world's [`Recorder`] exactly as the `stmr-world`
//! process writes them.

use std::path::{Path, PathBuf};
use std::time::Instant;

use stmr_agent::AgentError;
use stmr_config::Scenario;
use stmr_rundir::output::{self, OutputError};
pub use stmr_rundir::{Recorder, RunDirError, Summary};

use crate::sim::Simulation;

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Dir(#[from] RunDirError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error("could not start the simulation's threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
}

/// Where a run writes by default: `runs/<scenario>-<seed>/`.
#[must_use]
pub fn default_dir(scenario: &Scenario) -> PathBuf {
    PathBuf::from("runs").join(format!("{}-{}", scenario.name, scenario.seed))
}

/// The directory a new run writes: `out` under the overwrite rule of
/// [`stmr_rundir::output`], else the default [`default_dir`] or, when that is taken, the first
/// free `runs/<scenario>-<seed>-run<k>/`. A run never writes over another, nor beside foreign
/// files.
pub fn claim_run_dir(out: Option<&Path>, scenario: &Scenario, force: bool) -> Result<output::Claimed, OutputError> {
    if let Some(dir) = out {
        return output::claim(dir, output::Layout::run(), force);
    }
    let base = default_dir(scenario);
    let found = output::numbered(&base).find_map(|p| output::claim(&p, output::Layout::run(), false).ok());
    found.ok_or(OutputError::Taken(base, "a run directory, as do the next 9,998"))
}

/// Remove what a start that recorded nothing left, unless its logs say why it failed (a retry
/// into the same directory clears them). Returns an error only from the removal.
pub fn abandon_if_unrecorded(claimed: output::Claimed) -> Result<(), OutputError> {
    if claimed.recorded() || claimed.has_logs() { Ok(()) } else { claimed.abandon() }
}

/// Run `scenario` in process, its agents on `threads` threads (0: one per core; the run is the
/// same whatever the number), and write its run directory `dir`. `progress(tick)` is called
/// after every tick.
pub fn simulate_to_dir(
    scenario: &Scenario,
    dir: &Path,
    threads: usize,
    mut progress: impl FnMut(u64) + Send,
) -> Result<Summary, RunError> {
    let start = Instant::now();
    let mut recorder = Recorder::create(dir, scenario, None, "stmr sim")?;
    let mut sim = Simulation::new(scenario).with_threads(threads)?;
    sim.run(|view| -> Result<(), RunError> {
        recorder.record(view.frame, view.t, view.commands, view.reports)?;
        progress(view.frame.tick);
        Ok(())
    })?;
    Ok(recorder.finish(scenario, start.elapsed().as_secs_f64(), None)?)
}
