//! STMR swarm monitor (SPEC §6): interaction graphs built from attention reports, their
//! Laplacian spectra (λ₂, the Fiedler value), attentional work, and swarm metrics.
//!
//! Pure math: no I/O, deterministic (no hash-map iteration anywhere).

pub mod graph;
pub mod metrics;
pub mod tracker;

pub use graph::{Graph, NodeIndex, from_reports, lambda2};
pub use tracker::{AgentStats, MetricsRow, Tracker};
