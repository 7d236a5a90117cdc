//! A recorded run as an MCAP file for Foxglove (`stmr-monitor export RUN_DIR --mcap FILE`): the
//! scene of every tick, the metrics recomputed from the run log, the events, in simulated time.

use std::fs::File;
use std::path::Path;

use stmr_metrics::Tracker;
use stmr_proto::AgentId;
use stmr_rundir::runlog::{LogError, Record};

use crate::foxglove::Channels;
use crate::report::{ReportError, io, read_run_log};

/// What an export wrote.
#[derive(Debug)]
pub struct Exported {
    pub ticks: u64,
    pub events: u64,
    /// Where the run log is damaged, if it is: the records before it are exported.
    pub damage: Option<LogError>,
}

/// Write the run in `run` (a run directory) as the MCAP file `mcap`, which is not replaced
/// unless `force`.
pub fn export(run: &Path, mcap_path: &Path, force: bool) -> Result<Exported, ReportError> {
    let log = read_run_log(run)?;
    let mut records = log.records.into_iter();
    let Some(Record::Header { scenario, .. }) = records.next() else {
        return Err(ReportError::NoHeader(run.join("run.log")));
    };
    if mcap_path.exists() && !force {
        return Err(ReportError::Other(format!("{} exists: give --force to replace it", mcap_path.display())));
    }
    let ctx = foxglove::Context::new();
    let channels = Channels::new(&ctx);
    let file = File::create(mcap_path).map_err(io("creating", mcap_path))?;
    let mcap = foxglove::McapWriter::new()
        .context(&ctx)
        .create(std::io::BufWriter::new(file))
        .map_err(|e| ReportError::Other(format!("starting {}: {e}", mcap_path.display())))?;
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let mut tracker = Tracker::new(&ids, scenario.monitor.weights);
    let (mut ticks, mut events) = (0u64, 0u64);
    for r in records {
        match r {
            Record::Tick { t, frame, reports, .. } => {
                let row = tracker.observe(frame.tick, t, &frame.poses, &reports);
                let switches = reports.iter().filter(|r| r.stmd.is_some_and(|s| s.switched)).count() as u64;
                channels.tick(&frame, &reports, &row, switches);
                ticks += 1;
            }
            Record::Event { tick, agent, kind, detail } => {
                channels.event(tick as f64 * scenario.dt, agent, &kind, &detail);
                events += 1;
            }
            _ => {}
        }
    }
    mcap.close().map_err(|e| ReportError::Other(format!("finishing {}: {e}", mcap_path.display())))?;
    Ok(Exported { ticks, events, damage: log.error })
}
