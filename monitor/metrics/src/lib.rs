//! STMR swarm metrics: interaction graphs built from attention reports, their Laplacian spectra
//! (λ₂, the Fiedler value), attentional work, and the swarm's polarisation and heading
//! statistics, tracked tick by tick.
//!
//! Pure math, deterministic (no hash-map iteration anywhere), no I/O. The world's recorder, the
//! live monitor and the offline report all compute with this crate, so they agree byte for byte.

pub mod graph;
pub mod metrics;
pub mod tracker;

pub use graph::{Graph, NodeIndex, from_reports, lambda2, reports_connect};
pub use tracker::{AgentSummary, MetricsRow, Tracker};
