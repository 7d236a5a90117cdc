//! What the live monitor shows, in one place: the JSON snapshot (`--json`, `monitor/report`),
//! the plain line printed once per second, and the terminal dashboard are all renderings of
//! one [`View`].

use std::collections::{BTreeMap, VecDeque};

use stmr_metrics::MetricsRow;
use stmr_proto::ClockMode;

pub use stmr_net::DropTable;

/// The last values of the two sparkline series, one point per observed tick.
#[derive(Debug, Clone)]
pub struct History {
    cap: usize,
    /// (λ₂(G∪), polarisation) per tick, oldest first.
    points: VecDeque<(f64, f64)>,
}

impl History {
    /// At most `cap` points (at least one).
    #[must_use]
    pub fn new(cap: usize) -> Self {
        Self { cap: cap.max(1), points: VecDeque::new() }
    }

    pub fn push(&mut self, row: &MetricsRow) {
        if self.points.len() == self.cap {
            self.points.pop_front();
        }
        self.points.push_back((row.lambda2_union, row.polarisation));
    }

    /// The last `n` points, oldest first.
    pub fn last(&self, n: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.points.iter().skip(self.points.len().saturating_sub(n)).copied()
    }
}

/// The live monitor's state as shown to a user or a client.
#[derive(Debug, Clone)]
pub struct View {
    pub swarm: String,
    pub scenario: String,
    /// N of the scenario.
    pub agents: u32,
    /// Agents whose liveliness token is present.
    pub live: usize,
    /// The world's clock mode, once a clock message has arrived.
    pub mode: Option<ClockMode>,
    /// Steps of the run (ticks 0..=ticks), when the world announced it.
    pub ticks: Option<u64>,
    /// The latest complete tick.
    pub row: Option<MetricsRow>,
    /// STMD target switches over the last simulated second.
    pub switches_per_second: f64,
    pub drops: DropTable,
    pub history: History,
    /// The world announced the end of the run.
    pub finished: bool,
    /// The first tick this monitor saw: the union graph, the attentional work and the switch
    /// counts cover the run from there on (a monitor that joined late says so).
    pub since_tick: Option<u64>,
    /// Which weight of the attention edges the graphs use (the run's `[monitor] weights`).
    pub weights: stmr_proto::EdgeWeight,
}

impl View {
    #[must_use]
    pub fn new(swarm: &str, scenario: &stmr_config::Scenario) -> Self {
        Self {
            swarm: swarm.to_owned(),
            scenario: scenario.name.clone(),
            agents: scenario.agents,
            live: 0,
            mode: None,
            ticks: None,
            row: None,
            switches_per_second: 0.0,
            drops: DropTable::new(),
            history: History::new(600),
            finished: false,
            since_tick: None,
            weights: scenario.monitor.weights,
        }
    }

    /// Every process's drops added up.
    #[must_use]
    pub fn dropped_total(&self) -> u64 {
        self.drops.values().flat_map(BTreeMap::values).sum()
    }

    /// One line per process that dropped something: `dropped by agent/3: frame/decode 7, …`.
    #[must_use]
    pub fn drop_lines(&self) -> Vec<String> {
        self.drops
            .iter()
            .filter(|(_, counts)| counts.values().any(|&n| n > 0))
            .map(|(process, counts)| {
                let list: Vec<String> = counts.iter().map(|(reason, n)| format!("{reason} {n}")).collect();
                format!("dropped by {process}: {}", list.join(", "))
            })
            .collect()
    }

    /// The JSON snapshot printed by `--json` and served on `monitor/report`.
    #[must_use]
    pub fn json(&self) -> serde_json::Value {
        let row = self.row.as_ref();
        serde_json::json!({
            "swarm": self.swarm,
            "scenario": self.scenario,
            "agents": self.agents,
            "live_agents": self.live,
            "mode": self.mode,
            "ticks": self.ticks,
            "finished": self.finished,
            "tick": row.map(|r| r.tick),
            "t": row.map(|r| r.t),
            "lambda2": row.map(|r| r.lambda2),
            "lambda2_union": row.map(|r| r.lambda2_union),
            "attentional_work": row.map(|r| r.attentional_work),
            "polarisation": row.map(|r| r.polarisation),
            "mean_heading": row.map(|r| r.mean_heading),
            "heading_variance": row.map(|r| r.heading_variance),
            "circular_variance": row.map(|r| r.circular_variance),
            "switches_per_second": self.switches_per_second,
            "dropped": self.dropped_total(),
            "drops": self.drops,
            "since_tick": self.since_tick,
            "weights": self.weights,
        })
    }

    /// One line of text (plain output, once per second); `None` before the first complete tick.
    #[must_use]
    pub fn line(&self) -> Option<String> {
        let r = self.row.as_ref()?;
        Some(
            format!(
                "tick {:>6}  t {:>8.2} s  live {:>4}/{}  lambda2 {:>8.4}  lambda2_union {:>8.4}  work {:>10.3}  \
             polarisation {:.3}  mean_heading {:>7.3} rad  heading_variance {:.4} rad2  switches/s {:>5.1}  drops {}",
                r.tick,
                r.t,
                self.live,
                self.agents,
                r.lambda2,
                r.lambda2_union,
                r.attentional_work,
                r.polarisation,
                r.mean_heading,
                r.heading_variance,
                self.switches_per_second,
                self.dropped_total()
            ) + &self
                .since_tick
                .filter(|&t| t > 0)
                .map(|t| format!("  (union and work since tick {t}: joined late)"))
                .unwrap_or_default()
                + match self.weights {
                    stmr_proto::EdgeWeight::Coupling => "",
                    stmr_proto::EdgeWeight::Feedback => "  (graphs: feedback weights)",
                },
        )
    }
}

#[cfg(test)]
pub(crate) mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    pub fn scenario(agents: u32) -> stmr_config::Scenario {
        let text = format!("name = \"x\"\nagents = {agents}\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n");
        stmr_config::Scenario::from_toml_str(&text, "x.toml").unwrap()
    }

    pub fn row(tick: u64, l2u: f64, p: f64) -> MetricsRow {
        MetricsRow {
            tick,
            t: tick as f64 * 0.05,
            lambda2: 0.25,
            lambda2_union: l2u,
            attentional_work: 1.5,
            polarisation: p,
            mean_heading: std::f64::consts::FRAC_PI_2,
            heading_variance: 0.125,
            circular_variance: 1.0 - p,
        }
    }

    #[test]
    fn history_keeps_the_last_points() {
        let mut h = History::new(3);
        for k in 0..5 {
            h.push(&row(k, k as f64, 0.5));
        }
        let l: Vec<f64> = h.last(2).map(|p| p.0).collect();
        assert_eq!(l, [3.0, 4.0]);
        assert_eq!(h.last(10).count(), 3);
    }

    #[test]
    fn json_and_line_carry_every_quantity() {
        let mut v = View::new("sw", &scenario(4));
        assert_eq!(v.line(), None);
        v.live = 3;
        v.row = Some(row(7, 0.75, 0.5));
        v.switches_per_second = 2.0;
        v.drops.entry("monitor".into()).or_default().insert("frame/decode".into(), 4);
        v.drops.entry("agent/2".into()).or_default().insert("frame/decode".into(), 1);
        let j = v.json();
        assert_eq!(j["tick"], 7);
        assert_eq!(j["lambda2_union"], 0.75);
        assert_eq!(j["dropped"], 5);
        assert_eq!(j["drops"]["agent/2"]["frame/decode"], 1);
        assert_eq!(v.drop_lines(), ["dropped by agent/2: frame/decode 1", "dropped by monitor: frame/decode 4"]);
        let line = v.line().unwrap();
        for part in ["tick      7", "live    3/4", "lambda2_union   0.7500", "mean_heading   1.571 rad", "drops 5"] {
            assert!(line.contains(part), "{part:?} not in {line}");
        }
        // Which weighting the graphs use: in the snapshot always, on the line when not the default.
        assert_eq!(j["weights"], "coupling");
        assert!(!line.contains("weights"), "{line}");
        v.weights = stmr_proto::EdgeWeight::Feedback;
        assert_eq!(v.json()["weights"], "feedback");
        assert!(v.line().unwrap().ends_with("(graphs: feedback weights)"), "{:?}", v.line());
    }
}
