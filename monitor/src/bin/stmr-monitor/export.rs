//! `stmr-monitor export RUN_DIR --mcap FILE`: a recorded run as an MCAP file for Foxglove (the
//! scene of every tick, the metrics recomputed from the run log, the events), in simulated time.

use std::fs::File;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use stmr_metrics::Tracker;
use stmr_monitor::foxglove::{Channels, EVENTS, METRICS, SCENE};
use stmr_proto::AgentId;
use stmr_rundir::runlog::{Record, read_log};

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Run directory (holds `run.log`).
    run: PathBuf,
    /// The MCAP file to write (open it in Foxglove: File → Open local file).
    #[arg(long, value_name = "FILE")]
    mcap: PathBuf,
    /// Replace FILE if it exists.
    #[arg(long)]
    force: bool,
}

pub fn main(args: &ExportArgs) -> ExitCode {
    match export(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-monitor: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn export(args: &ExportArgs) -> anyhow::Result<()> {
    let path = args.run.join("run.log");
    let log = read_log(File::open(&path).with_context(|| format!("opening {}", path.display()))?)
        .with_context(|| format!("reading {}", path.display()))?;
    if let Some(e) = &log.error {
        eprintln!("warning: {}: damaged at {e}; exporting the records before it", path.display());
    }
    let mut records = log.records.into_iter();
    let Some(Record::Header { scenario, .. }) = records.next() else {
        anyhow::bail!("{}: no header record", path.display())
    };
    if args.mcap.exists() && !args.force {
        anyhow::bail!("{} exists: give --force to replace it", args.mcap.display());
    }
    let ctx = foxglove::Context::new();
    let channels = Channels::new(&ctx);
    let mcap = foxglove::McapWriter::new()
        .context(&ctx)
        .create(std::io::BufWriter::new(
            File::create(&args.mcap).with_context(|| format!("creating {}", args.mcap.display()))?,
        ))
        .with_context(|| format!("starting {}", args.mcap.display()))?;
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
    mcap.close().with_context(|| format!("finishing {}", args.mcap.display()))?;
    println!(
        "wrote {}: {ticks} ticks on {SCENE} and {METRICS}, {events} events on {EVENTS} (simulated time; open it in Foxglove)",
        args.mcap.display()
    );
    Ok(())
}
