//! The `stmr` launcher's library: built-in scenarios, the in-process simulator (`stmr sim`) and
//! run directories, and the paper's figure suite (`stmr paper`). The binary in `main.rs` only parses arguments and prints.

pub mod bench;
pub mod bundle;
pub mod floor;
pub mod paper;
pub mod procstat;
pub mod render;
pub mod run;
pub mod scale;
pub mod scenarios;
pub mod sim;
pub mod sweep;
pub mod tls;
pub mod up;
