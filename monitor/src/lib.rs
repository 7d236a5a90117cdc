//! STMR swarm monitor: the live monitor, the offline report and comparison of recorded runs,
//! and their plots. The metrics themselves are computed by `stmr-metrics`.

pub mod compare;
#[cfg(feature = "runtime")]
pub mod export;
#[cfg(feature = "runtime")]
pub mod foxglove;
#[cfg(feature = "runtime")]
pub mod live;
pub mod plot;
pub mod report;
#[cfg(feature = "runtime")]
pub mod web;
