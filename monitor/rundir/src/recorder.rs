//! The recorder of a run directory and the typed `summary.json`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use stmr_config::Scenario;
pub use stmr_metrics::AgentSummary;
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

/// An [`Event`]'s `agent` when it concerns the whole run (a forged frame), not one agent.
pub const NO_AGENT: AgentId = AgentId::MAX;

/// Something that happened to an agent (or, with [`NO_AGENT`], to the run) during a distributed run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub tick: u64,
    pub agent: AgentId,
    /// `lost` (liveliness gone or deadline missed: the agent is stopped), `joined`, `rejoined`,
    /// `watchdog` (real time: its command went stale and it was stopped), `left`; the relay adds
    /// `odometry-lost` (its robot's odometry stopped: stopped) and `resumed` (moving again);
    /// `conflict` (two different commands for the agent and one tick) and `forged-frame` (a frame
    /// of the run the world did not publish) are possible forgeries.
    pub kind: String,
    pub detail: String,
}

/// Pose-to-command latency statistics (real time), in milliseconds: from the world's
/// publication of a frame to the arrival of each agent's first command decided on it, late
/// ones included (a command that misses its tick but arrives within the watchdog's reach is
/// still driven on, and is counted in `missed_ticks` as well).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// Latency samples of a run of any length in bounded memory: logarithmic bins 0.5 % wide from
/// 1 µs to about 1,000 s (a value is reported as its bin's geometric middle, within 0.25 %),
/// the maximum exact. [`Latency::from_samples`] keeps every sample; this is for a run loop that
/// records one per agent-tick for hours.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    bins: Vec<u64>,
    samples: u64,
    max_ms: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { bins: vec![0; Self::BINS], samples: 0, max_ms: 0.0 }
    }
}

impl LatencyHistogram {
    const LOWEST_MS: f64 = 1e-3;
    const RATIO: f64 = 1.005;
    /// ln(1e9) / ln(1.005): 1 µs to 1,000 s.
    const BINS: usize = 4155;

    fn bin(ms: f64) -> usize {
        if ms.is_nan() || ms <= Self::LOWEST_MS {
            return 0;
        }
        // Finite and positive, below BINS after the clamp: the cast is exact.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let i = ((ms / Self::LOWEST_MS).ln() / Self::RATIO.ln()).floor().min((Self::BINS - 1) as f64) as usize;
        i
    }

    /// Record one sample (ms).
    pub fn record(&mut self, ms: f64) {
        self.bins[Self::bin(ms)] += 1;
        self.samples += 1;
        if ms > self.max_ms {
            self.max_ms = ms;
        }
    }

    /// The statistics, with the run's tick counts: nearest-rank percentiles as
    /// [`Latency::from_samples`] takes them, to the bins' resolution.
    #[must_use]
    pub fn finish(&self, missed_ticks: u64, late_world_ticks: u64) -> Latency {
        let pct = |p: f64| {
            if self.samples == 0 {
                return 0.0;
            }
            // The rank is at most samples − 1: the cast is exact.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let rank = ((self.samples - 1) as f64 * p).round() as u64;
            let mut seen = 0;
            for (i, &n) in self.bins.iter().enumerate() {
                seen += n;
                if seen > rank {
                    let middle = Self::LOWEST_MS * Self::RATIO.powf(i as f64 + 0.5);
                    return middle.min(self.max_ms);
                }
            }
            self.max_ms
        };
        Latency {
            samples: self.samples,
            p50_ms: pct(0.5),
            p99_ms: pct(0.99),
            max_ms: self.max_ms,
            missed_ticks,
            late_world_ticks,
        }
    }
}

/// What a distributed run adds to the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuntimeSummary {
    pub mode: ClockMode,
    pub events: Vec<Event>,
    /// Dropped inbound samples by process (`world`, `monitor`, `agent/<id>`: every process that
    /// answered the world's query at the end of the run), then by `key/reason`.
    pub drops: BTreeMap<String, BTreeMap<String, u64>>,
    /// All of them added up.
    pub dropped_total: u64,
    pub latency: Option<Latency>,
    /// Why the run was degraded (an agent lost for good, more than 1 % of agent-ticks missed,
    /// an interruption), one sentence each; empty for a healthy run. Rejected traffic alone is
    /// not among them: it is in `drops`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub problems: Vec<String>,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// False when the distributed run was degraded: see `runtime.problems`.
    #[serde(default = "healthy_by_default")]
    pub healthy: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runtime: Option<RuntimeSummary>,
}

fn healthy_by_default() -> bool {
    true
}

/// The summary's file name in a run directory.
pub const SUMMARY_FILE: &str = "summary.json";

impl Summary {
    /// The text of `summary.json`: pretty-printed JSON and a final newline.
    pub fn to_json(&self) -> Result<String, RunDirError> {
        let mut text = serde_json::to_string_pretty(self)?;
        text.push('\n');
        Ok(text)
    }

    /// Parse the text of a `summary.json`.
    pub fn from_json(text: &str) -> Result<Self, RunDirError> {
        Ok(serde_json::from_str(text)?)
    }

    /// Read a `summary.json` (`path` is the file, e.g. `dir.join(SUMMARY_FILE)`).
    pub fn read(path: &Path) -> Result<Self, RunDirError> {
        let text = std::fs::read_to_string(path).map_err(io(path))?;
        Self::from_json(&text)
    }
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
            tracker: Tracker::new(&ids, scenario.monitor.weights),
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
        // Report k is usually agent k's (both simulators); then look it up, else search.
        let by_index = reports.iter().enumerate().all(|(k, r)| usize::try_from(r.agent).is_ok_and(|a| a == k));
        let target = |id: AgentId| {
            let report = if by_index {
                usize::try_from(id).ok().and_then(|k| reports.get(k))
            } else {
                reports.iter().find(|r| r.agent == id)
            };
            report.and_then(|r| r.stmd.and_then(|s| s.target))
        };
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
        let agents = self.tracker.agent_summaries();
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
            healthy: runtime.as_ref().is_none_or(|r| r.problems.is_empty()),
            runtime,
        };
        let spath = self.dir.join(SUMMARY_FILE);
        std::fs::write(&spath, summary.to_json()?).map_err(io(&spath))?;
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_histogram_gives_the_exact_percentiles_to_its_resolution() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for n in [1usize, 2, 3, 100, 20_000] {
            // Latency-like: mostly a few ms, a long tail, some exact zeros.
            let samples: Vec<f64> = (0..n)
                .map(|_| match rng.random_range(0..10) {
                    0 => 0.0,
                    1 => rng.random_range(10.0..500.0),
                    _ => rng.random_range(0.2..8.0),
                })
                .collect();
            let mut h = LatencyHistogram::default();
            for &x in &samples {
                h.record(x);
            }
            let (got, want) = (h.finish(3, 4), Latency::from_samples(samples, 3, 4));
            assert_eq!((got.samples, got.missed_ticks, got.late_world_ticks), (want.samples, 3, 4));
            assert_eq!(got.max_ms, want.max_ms, "the maximum is exact");
            for (g, w) in [(got.p50_ms, want.p50_ms), (got.p99_ms, want.p99_ms)] {
                // Within the bin (0.5 %), or both in the lowest bin (≤ 1 µs).
                assert!((g - w).abs() <= w * 0.0051 || (w <= 1e-3 && g <= 1.01e-3), "{n} samples: {g} for {w}");
            }
        }
        assert_eq!(LatencyHistogram::default().finish(0, 0), Latency::from_samples(Vec::new(), 0, 0));
    }

    fn summary() -> Summary {
        let text = "name = \"s\"\nagents = 2\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n";
        let scenario = Scenario::from_toml_str(text, "s.toml").unwrap();
        let row = MetricsRow { tick: 20, t: 1.0, lambda2: 0.5, polarisation: f64::NAN, ..MetricsRow::default() };
        let mut drops = BTreeMap::new();
        drops.insert("world".to_owned(), BTreeMap::from([("cmd/decode".to_owned(), 3)]));
        Summary {
            seed: scenario.seed,
            n: scenario.agents,
            ticks: 20,
            dt: scenario.dt,
            average_dwell_time_bound: scenario.dwell.average_dwell_time(),
            total_switches: 2,
            agents: vec![
                AgentSummary { agent: 0, switches: 2, average_dwell_time: Some(0.5), final_target: Some(1) },
                AgentSummary { agent: 1, switches: 0, average_dwell_time: None, final_target: None },
            ],
            final_metrics: Some(row),
            wall_seconds: 0.25,
            healthy: false,
            runtime: Some(RuntimeSummary {
                mode: ClockMode::Lockstep,
                events: vec![Event { tick: 3, agent: 1, kind: "lost".into(), detail: "deadline".into() }],
                drops,
                dropped_total: 3,
                latency: Some(Latency::from_samples(vec![1.0, 2.0], 1, 0)),
                problems: vec!["agent 1 lost at tick 3 and never back".into()],
            }),
            scenario,
        }
    }

    #[test]
    fn summary_json_reads_back_to_the_same_summary_and_the_same_bytes() {
        let s = summary();
        let text = s.to_json().unwrap();
        assert!(text.ends_with("}\n"));
        // NaN travels as null (serde_json's rule) and comes back as NaN.
        assert!(text.contains("\"polarisation\": null"), "{text}");
        let back = Summary::from_json(&text).unwrap();
        assert_eq!(back.to_json().unwrap(), text);
        assert!(back.final_metrics.is_some_and(|m| m.polarisation.is_nan() && m.lambda2 == 0.5));
        let (mut a, mut b) = (s.clone(), back);
        (a.final_metrics, b.final_metrics) = (None, None);
        assert_eq!(a, b);
        // Without a runtime (in process) the key is absent, and still reads back.
        let mut local = s;
        local.runtime = None;
        let text = local.to_json().unwrap();
        assert!(!text.contains("\"runtime\""));
        assert_eq!(Summary::from_json(&text).unwrap().runtime, None);
    }

    #[test]
    fn a_recorded_summary_is_read_back_from_its_run_directory() {
        let tmp = tempfile::tempdir().unwrap();
        let s = summary();
        let rec = Recorder::create(tmp.path(), &s.scenario, None, "test").unwrap();
        let written = rec.finish(&s.scenario, 0.5, None).unwrap();
        let read = Summary::read(&tmp.path().join(SUMMARY_FILE)).unwrap();
        assert_eq!(read, written);
        assert_eq!(std::fs::read_to_string(tmp.path().join(SUMMARY_FILE)).unwrap(), written.to_json().unwrap());
        assert!(matches!(Summary::read(&tmp.path().join("nope.json")), Err(RunDirError::Io { .. })));
    }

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
