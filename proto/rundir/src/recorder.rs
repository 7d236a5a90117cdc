//! The recorder of a run directory and the typed `summary.json`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde::Serialize;
use stmr_config::Scenario;
use stmr_metrics::{MetricsRow, Tracker};
use stmr_proto::{AgentId, AttentionReport, ClockMode, PoseFrame, VelocityCommand};

use crate::metrics_csv::MetricsWriter;
use crate::runlog::{LogWriter, Record};
use crate::trajectories::TrajectoryWriter;

/// Why a run directory could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("summary.json: {0}")]
    Json(#[from] serde_json::Error),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunDirError + '_ {
    move |source| RunDirError::Io { path: path.to_owned(), source }
}

/// Per-agent switching statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentSummary {
    pub agent: AgentId,
    pub switches: u64,
    /// (t − t₀) / N_σ (s); null with no switch.
    pub average_dwell_time: Option<f64>,
    pub final_target: Option<AgentId>,
}

/// Something that happened to an agent during a distributed run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    pub tick: u64,
    pub agent: AgentId,
    /// `lost` (liveliness gone or deadline missed: the agent is stopped), `joined`, `rejoined`,
    /// `watchdog` (real time: its command went stale and it was stopped), `left`; the relay adds
    /// `odometry-lost` (its robot's odometry stopped: stopped) and `resumed` (moving again).
    pub kind: String,
    pub detail: String,
}

/// Pose-to-command latency statistics (real time), in milliseconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Latency {
    pub samples: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Agent-ticks whose command had not arrived when the world integrated that tick.
    pub missed_ticks: u64,
    /// Ticks the world's own loop started later than one period.
    pub late_world_ticks: u64,
}

impl Latency {
    /// Statistics of `samples_ms` (any order; nearest-rank percentiles) with the tick counts.
    #[must_use]
    pub fn from_samples(mut samples_ms: Vec<f64>, missed_ticks: u64, late_world_ticks: u64) -> Self {
        samples_ms.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            if samples_ms.is_empty() {
                return 0.0;
            }
            // p ∈ [0, 1] and the index is at most len − 1: the cast is exact.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let i = ((samples_ms.len() - 1) as f64 * p).round() as usize;
            samples_ms[i]
        };
        Self {
            samples: samples_ms.len() as u64,
            p50_ms: pct(0.5),
            p99_ms: pct(0.99),
            max_ms: samples_ms.last().copied().unwrap_or(0.0),
            missed_ticks,
            late_world_ticks,
        }
    }
}

/// What a distributed run adds to the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RuntimeSummary {
    pub mode: ClockMode,
    pub events: Vec<Event>,
    /// Dropped inbound samples by process (`world`, `monitor`, `agent/<id>`: every process that
    /// answered the world's query at the end of the run), then by `key/reason`.
    pub drops: BTreeMap<String, BTreeMap<String, u64>>,
    /// All of them added up.
    pub dropped_total: u64,
    pub latency: Option<Latency>,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The scenario as run, every default resolved.
    pub scenario: Scenario,
    pub seed: u64,
    pub n: u32,
    /// Steps taken; ticks 0..=ticks are recorded.
    pub ticks: u64,
    pub dt: f64,
    /// N_a the dwell gate enforced (s).
    pub average_dwell_time_bound: f64,
    pub total_switches: u64,
    pub agents: Vec<AgentSummary>,
    /// The last recorded tick's metrics (null when no tick was recorded).
    pub final_metrics: Option<MetricsRow>,
    pub wall_seconds: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runtime: Option<RuntimeSummary>,
}

/// Streams one run into its directory.
#[derive(Debug)]
pub struct Recorder {
    dir: PathBuf,
    tpath: PathBuf,
    mpath: PathBuf,
    lpath: PathBuf,
    traj: TrajectoryWriter<BufWriter<File>>,
    metrics: MetricsWriter<BufWriter<File>>,
    log: LogWriter<BufWriter<File>>,
    tracker: Tracker,
    last: Option<MetricsRow>,
}

impl Recorder {
    /// Create `dir` and start its CSV files and its run log (`run.log`, whose header names the
    /// scenario, the clock mode and the writer).
    pub fn create(dir: &Path, scenario: &Scenario, mode: Option<ClockMode>, writer: &str) -> Result<Self, RunDirError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let tpath = dir.join("trajectories.csv");
        let mpath = dir.join("metrics.csv");
        let lpath = dir.join("run.log");
        let mut log = LogWriter::new(BufWriter::new(File::create(&lpath).map_err(io(&lpath))?)).map_err(io(&lpath))?;
        log.write(&Record::Header { scenario: Box::new(scenario.clone()), mode, writer: writer.to_owned() })
            .map_err(io(&lpath))?;
        let traj =
            TrajectoryWriter::new(BufWriter::new(File::create(&tpath).map_err(io(&tpath))?)).map_err(io(&tpath))?;
        let metrics =
            MetricsWriter::new(BufWriter::new(File::create(&mpath).map_err(io(&mpath))?)).map_err(io(&mpath))?;
        let ids: Vec<AgentId> = (0..scenario.agents).collect();
        Ok(Self {
            dir: dir.to_owned(),
            tpath,
            mpath,
            lpath,
            traj,
            metrics,
            log,
            tracker: Tracker::new(&ids),
            last: None,
        })
    }

    /// Record tick `frame.tick` at time `t` with the commands and attention reports of the
    /// decisions taken from it (any order, any subset: an agent that did not report has no
    /// target that tick).
    pub fn record(
        &mut self,
        frame: &PoseFrame,
        t: f64,
        commands: &[VelocityCommand],
        reports: &[AttentionReport],
    ) -> Result<MetricsRow, RunDirError> {
        self.log
            .write(&Record::Tick { t, frame: frame.clone(), commands: commands.to_vec(), reports: reports.to_vec() })
            .map_err(io(&self.lpath))?;
        let target = |id: AgentId| reports.iter().find(|r| r.agent == id).and_then(|r| r.stmd.and_then(|s| s.target));
        self.traj.write_tick(frame, t, target).map_err(io(&self.tpath))?;
        let row = self.tracker.observe(frame.tick, t, &frame.poses, reports);
        self.metrics.write_row(&row).map_err(io(&self.mpath))?;
        self.last = Some(row);
        Ok(row)
    }

    /// Log an agent event.
    pub fn event(&mut self, e: &Event) -> Result<(), RunDirError> {
        let record = Record::Event { tick: e.tick, agent: e.agent, kind: e.kind.clone(), detail: e.detail.clone() };
        self.log.write(&record).map_err(io(&self.lpath))
    }

    /// The monitor state so far.
    #[must_use]
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// Flush the CSV files and write `summary.json`.
    pub fn finish(
        self,
        scenario: &Scenario,
        wall_seconds: f64,
        runtime: Option<RuntimeSummary>,
    ) -> Result<Summary, RunDirError> {
        let mut log = self.log;
        if let Some(rt) = &runtime {
            for (process, counts) in &rt.drops {
                let counts = counts.iter().map(|(k, v)| (k.clone(), *v)).collect();
                let record = if process == "world" {
                    Record::Drops { counts }
                } else {
                    Record::ProcessDrops { process: process.clone(), counts }
                };
                log.write(&record).map_err(io(&self.lpath))?;
            }
        }
        log.write(&Record::End { ticks: self.last.map_or(0, |r| r.tick), wall_seconds }).map_err(io(&self.lpath))?;
        self.traj.finish().map_err(io(&self.tpath))?;
        self.metrics.finish().map_err(io(&self.mpath))?;
        let agents: Vec<AgentSummary> = self
            .tracker
            .agent_stats()
            .into_iter()
            .map(|a| AgentSummary {
                agent: a.agent,
                switches: a.switches,
                average_dwell_time: a.average_dwell_time,
                final_target: a.target,
            })
            .collect();
        let summary = Summary {
            scenario: scenario.clone(),
            seed: scenario.seed,
            n: scenario.agents,
            ticks: self.last.map_or(0, |r| r.tick),
            dt: scenario.dt,
            average_dwell_time_bound: scenario.dwell.average_dwell_time(),
            total_switches: agents.iter().map(|a| a.switches).sum(),
            agents,
            final_metrics: self.last,
            wall_seconds,
            runtime,
        };
        let spath = self.dir.join("summary.json");
        let mut text = serde_json::to_string_pretty(&summary)?;
        text.push('\n');
        std::fs::write(&spath, text).map_err(io(&spath))?;
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::Latency;

    #[test]
    fn latency_percentiles_are_nearest_rank_of_the_sorted_samples() {
        // 1..=100 ms, shuffled: p50 is the sample at index round(99 · 0.5) = 50, p99 at 98.
        let samples: Vec<f64> = (0..100).map(|i| f64::from((i * 37) % 100 + 1)).collect();
        let l = Latency::from_samples(samples, 3, 1);
        assert_eq!((l.samples, l.p50_ms, l.p99_ms, l.max_ms), (100, 51.0, 99.0, 100.0));
        assert_eq!((l.missed_ticks, l.late_world_ticks), (3, 1));
        let none = Latency::from_samples(Vec::new(), 0, 0);
        assert_eq!((none.samples, none.p50_ms, none.max_ms), (0, 0.0, 0.0));
    }
}
