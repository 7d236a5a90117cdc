//! Experiments on the swarm: the paper's figures and claims (`stmr paper`), the distributed
//! runtime's benchmark and the floor it is measured against (`stmr bench`), and how one process
//! scales with N (`stmr bench --scale`), and the runtime as the agent processes grow in number
//! (`stmr bench --processes`).

pub mod bench;
pub mod floor;
pub mod paper;
pub mod processes;
pub mod procstat;
pub mod scale;
