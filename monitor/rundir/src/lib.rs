//! Run directories: `run.log` (the authoritative record of a run, [`runlog`]),
//! `trajectories.csv`, `metrics.csv` and `summary.json`, written the same way by `stmr sim` and
//! by the world process, so that a lockstep run of separate processes and an in-process run give
//! byte-identical files; and read back the same way by reports and comparisons.
//!
//! The metrics come from `stmr-metrics`' `Tracker`, fed the world's authoritative record of
//! every tick (poses and attention reports).

pub mod metrics_csv;
pub mod output;
mod recorder;
pub mod runlog;
pub mod trajectories;

pub use recorder::*;
