//! STMR swarm monitor (SPEC §6): interaction graphs built from attention reports, their
//! Laplacian spectra (λ₂, the Fiedler value), attentional work, and swarm metrics.
//!
//! Pure math, deterministic (no hash-map iteration anywhere); the only output is the CSV
//! formatting of [`record`], which writes to any `io::Write` the caller gives it.

pub mod graph;
pub mod metrics;
pub mod plot;
pub mod record;
pub mod tracker;

pub use graph::{Graph, NodeIndex, from_reports, lambda2};
pub use tracker::{AgentStats, MetricsRow, Tracker};
