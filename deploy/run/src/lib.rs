//! Running swarms: the in-process simulator and its run directories (`stmr sim`), the process
//! launcher (`stmr up`: router, world, monitor and one process per agent) and sweeps over
//! parameters and seeds (`stmr sweep`).

pub mod sim;
pub mod simulate;
pub mod sweep;
pub mod sweep_run;
pub mod up;
