//! Per-tick monitor state: instantaneous and union graphs, λ₂, attentional work, swarm
//! metrics and per-agent switching statistics.

use stmr_proto::{AgentId, AttentionReport, EdgeWeight, Pose};

use crate::graph::{Graph, NodeIndex, from_reports, lambda2, reports_connect};
use crate::metrics;

/// The monitor's quantities at one tick. In JSON a NaN is written as `null` (serde_json's
/// rule) and read back as NaN.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MetricsRow {
    /// Tick number.
    pub tick: u64,
    /// Time of the tick (s).
    #[serde(deserialize_with = "nan_if_null")]
    pub t: f64,
    /// λ₂ of the instantaneous graph G(t) over the live agents.
    #[serde(deserialize_with = "nan_if_null")]
    pub lambda2: f64,
    /// λ₂ of the union graph G∪(t) over the tracker's fixed node set.
    #[serde(deserialize_with = "nan_if_null")]
    pub lambda2_union: f64,
    /// Attentional work W(t) = ∫ λ₂(G∪) dt (trapezoid; 0 at the first tick).
    #[serde(deserialize_with = "nan_if_null")]
    pub attentional_work: f64,
    /// Polarisation of the live agents' headings.
    #[serde(deserialize_with = "nan_if_null")]
    pub polarisation: f64,
    /// Circular mean heading (rad).
    #[serde(deserialize_with = "nan_if_null")]
    pub mean_heading: f64,
    /// Mean squared wrapped deviation from the mean heading (rad²).
    #[serde(deserialize_with = "nan_if_null")]
    pub heading_variance: f64,
    /// 1 − polarisation.
    #[serde(deserialize_with = "nan_if_null")]
    pub circular_variance: f64,
}

/// An f64 that JSON may carry as `null` (how serde_json writes NaN).
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Switching statistics of one agent: the tracker's running view, and the `agents` entries of
/// a run's `summary.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AgentSummary {
    /// The agent.
    pub agent: AgentId,
    /// Number of reports with `stmd.switched == true`.
    pub switches: u64,
    /// (t_last − t_first) / switches over the observed ticks (s); `None` (null) with no switch.
    pub average_dwell_time: Option<f64>,
    /// The latest reported STMD target (at the end of a run, the final one).
    pub final_target: Option<AgentId>,
}

#[derive(Debug, Clone, Copy, Default)]
struct SwitchState {
    switches: u64,
    target: Option<AgentId>,
}

/// Monitor state fed one tick at a time by [`Tracker::observe`].
#[derive(Debug, Clone)]
pub struct Tracker {
    index: NodeIndex,
    /// Which weight of the report edges the graphs use.
    weights: EdgeWeight,
    union: Graph,
    /// The union graph's components, kept as its edges arrive: while it has more than one,
    /// λ₂(G∪) = 0 without looking at the graph.
    parts: UnionFind,
    lambda2_union: f64,
    work: f64,
    /// Time of the first and of the latest observed tick.
    span: Option<(f64, f64)>,
    dropped: u64,
    agents: Vec<SwitchState>,
}

impl Tracker {
    /// A tracker whose union graph has the fixed node set `agents` (sorted, deduplicated), and
    /// whose graphs weigh each reported edge by `weights`.
    #[must_use]
    pub fn new(agents: &[AgentId], weights: EdgeWeight) -> Self {
        let index = NodeIndex::new(agents);
        let n = index.len();
        Self {
            index,
            weights,
            union: Graph::new(n),
            parts: UnionFind::new(n),
            lambda2_union: 0.0,
            work: 0.0,
            span: None,
            dropped: 0,
            agents: vec![SwitchState::default(); n],
        }
    }

    /// One tick: poses of the live agents at tick `tick` (time t) and the attention reports of
    /// the decisions taken from those poses. Returns that tick's row.
    ///
    /// G(t) has the live agents (those with a pose) as nodes; a report edge with an endpoint
    /// that is not live, or not in the fixed node set, is ignored and counted in
    /// [`Tracker::dropped_edges`]. Switches and targets are taken from every report whose agent
    /// is in the fixed node set.
    pub fn observe(&mut self, tick: u64, t: f64, poses: &[Pose], reports: &[AttentionReport]) -> MetricsRow {
        let live_ids: Vec<AgentId> = poses.iter().map(|p| p.agent).collect();
        let live = NodeIndex::new(&live_ids);
        let mut dropped_live = 0usize;
        // Most ticks' graphs are disconnected (an STMR agent attends to one other): then
        // λ₂(G) = 0 without building G.
        let w = self.weights;
        let l2 = if reports_connect(&live, reports, w, &mut dropped_live) {
            lambda2(&from_reports(&live, reports, w, &mut 0))
        } else {
            0.0
        };
        self.dropped += dropped_live as u64;

        // Union: max of every G(t) over the fixed node set, edge by edge (G(t) is the max of
        // its directed edges, so this equals the element-wise max of the graphs).
        let mut changed = false;
        for r in reports {
            let a = self.index.get(r.agent);
            let a_live = live.get(r.agent).is_some();
            if let (Some(a), Some(s)) = (a, r.stmd) {
                let st = &mut self.agents[a];
                st.switches += u64::from(s.switched);
                st.target = s.target;
            }
            for e in &r.edges {
                if !a_live || live.get(e.neighbour).is_none() {
                    continue; // counted by from_reports
                }
                match (a, self.index.get(e.neighbour)) {
                    (Some(i), Some(j)) => {
                        if self.union.raise(i, j, e.weight_under(w)) {
                            changed = true;
                            self.parts.join(i, j);
                        }
                    }
                    _ => self.dropped += 1,
                }
            }
        }
        let prev = self.lambda2_union;
        if changed {
            self.lambda2_union = if self.parts.count() > 1 { 0.0 } else { lambda2(&self.union) };
        }

        match &mut self.span {
            None => self.span = Some((t, t)),
            Some((_, last)) => {
                self.work += (t - *last) * (prev + self.lambda2_union) / 2.0;
                *last = t;
            }
        }

        let headings: Vec<f64> = poses.iter().map(|p| p.theta).collect();
        let polarisation = metrics::polarisation(&headings);
        MetricsRow {
            tick,
            t,
            lambda2: l2,
            lambda2_union: self.lambda2_union,
            attentional_work: self.work,
            polarisation,
            mean_heading: metrics::mean_heading(&headings),
            heading_variance: metrics::heading_variance(&headings),
            circular_variance: 1.0 - polarisation,
        }
    }

    /// Switching statistics of every agent of the fixed node set, in id order.
    #[must_use]
    pub fn agent_summaries(&self) -> Vec<AgentSummary> {
        let elapsed = self.span.map_or(0.0, |(first, last)| last - first);
        self.index
            .ids()
            .iter()
            .zip(&self.agents)
            .map(|(&agent, st)| AgentSummary {
                agent,
                switches: st.switches,
                average_dwell_time: metrics::average_dwell_time(elapsed, st.switches),
                final_target: st.target,
            })
            .collect()
    }

    /// Which edge weight the graphs use.
    #[must_use]
    pub fn weights(&self) -> EdgeWeight {
        self.weights
    }

    /// The union graph G∪ over the fixed node set (node k is the k-th smallest id).
    #[must_use]
    pub fn union_graph(&self) -> &Graph {
        &self.union
    }

    /// Total number of directed report edges ignored so far (an endpoint not live at its tick,
    /// or not in the fixed node set).
    #[must_use]
    pub fn dropped_edges(&self) -> u64 {
        self.dropped
    }
}

/// Disjoint sets of nodes (union by size, path halving), counting its sets.
#[derive(Debug, Clone)]
struct UnionFind {
    parent: Vec<usize>,
    size: Vec<usize>,
    count: usize,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self { parent: (0..n).collect(), size: vec![1; n], count: n }
    }

    fn root(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    fn join(&mut self, a: usize, b: usize) {
        let (mut a, mut b) = (self.root(a), self.root(b));
        if a == b {
            return;
        }
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a;
        self.size[a] += self.size[b];
        self.count -= 1;
    }

    fn count(&self) -> usize {
        self.count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use stmr_proto::{AttentionEdge, StmdReport};

    fn pose(agent: AgentId, tick: u64, theta: f64) -> Pose {
        Pose { agent, tick, stamp: 0.0, x: 0.0, y: 0.0, theta, v: 0.0, omega: 0.0 }
    }

    fn edge_report(agent: AgentId, tick: u64, neighbour: AgentId, weight: f64) -> AttentionReport {
        AttentionReport { agent, tick, edges: vec![AttentionEdge { neighbour, weight, feedback: weight }], stmd: None }
    }

    #[test]
    fn under_the_feedback_weighting_the_graphs_fade_as_the_feedback_does() {
        // Two agents coupled with weight 1 while the term each takes from the other falls to 0,
        // as two aligning Vicsek agents'. A two-node graph of weight w has λ₂ = 2w.
        let feedback = [1.0, 0.5, 0.25, 0.0];
        let mut tracks = EdgeWeight::ALL.map(|w| (w, Tracker::new(&[0, 1], w), Vec::new()));
        for (tick, &f) in feedback.iter().enumerate() {
            let tick = tick as u64;
            let poses = [pose(0, tick, 0.0), pose(1, tick, 0.0)];
            let edge = AttentionEdge { neighbour: 1, weight: 1.0, feedback: f };
            let reports = [AttentionReport { agent: 0, tick, edges: vec![edge], stmd: None }];
            for (_, tr, rows) in &mut tracks {
                rows.push(tr.observe(tick, tick as f64, &poses, &reports));
            }
        }
        let [(_, coupling, c), (_, fed, f)] = &tracks;
        assert_eq!((coupling.weights(), fed.weights()), (EdgeWeight::Coupling, EdgeWeight::Feedback));
        let l2 = |rows: &[MetricsRow]| rows.iter().map(|r| r.lambda2).collect::<Vec<_>>();
        let l2u = |rows: &[MetricsRow]| rows.iter().map(|r| r.lambda2_union).collect::<Vec<_>>();
        let close = |got: Vec<f64>, want: [f64; 4]| got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-12);
        assert!(close(l2(c), [2.0; 4]), "{:?}", l2(c));
        assert!(close(l2u(c), [2.0; 4]), "{:?}", l2u(c));
        assert!(close(l2(f), [2.0, 1.0, 0.5, 0.0]), "{:?}", l2(f));
        // The union keeps each edge's largest weight: it does not fade.
        assert!(close(l2u(f), [2.0; 4]), "{:?}", l2u(f));
        assert!((f[3].attentional_work - 6.0).abs() < 1e-12, "{}", f[3].attentional_work);
    }

    #[test]
    fn union_monotone_and_work_is_trapezoid() {
        const N: u32 = 12;
        let ids: Vec<AgentId> = (0..N).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
        let mut tr = Tracker::new(&ids, EdgeWeight::Coupling);
        let mut rows = Vec::new();
        let mut t = 0.0;
        let mut all_live_ticks = 0;
        let mut expect_dropped = 0u64;
        for tick in 0..300u64 {
            t += rng.random_range(0.01..0.2);
            let all_live = rng.random_range(0..3) > 0;
            let live: Vec<AgentId> = ids.iter().copied().filter(|_| all_live || rng.random_range(0..4) > 0).collect();
            let poses: Vec<Pose> = live.iter().map(|&a| pose(a, tick, rng.random_range(-3.0..3.0))).collect();
            let reports: Vec<AttentionReport> = live
                .iter()
                .map(|&a| {
                    let mut nb = rng.random_range(0..N - 1);
                    if nb >= a {
                        nb += 1;
                    }
                    if !live.contains(&nb) {
                        expect_dropped += 1;
                    }
                    edge_report(a, tick, nb, rng.random_range(0.0..1.0f64).powi(4))
                })
                .collect();
            let row = tr.observe(tick, t, &poses, &reports);
            if let Some(prev) = rows.last() {
                let prev: &MetricsRow = prev;
                assert!(row.lambda2_union >= prev.lambda2_union, "tick {tick}");
            }
            if all_live {
                all_live_ticks += 1;
                assert!(
                    row.lambda2_union >= row.lambda2 - 1e-9,
                    "tick {tick}: {} < {}",
                    row.lambda2_union,
                    row.lambda2
                );
            }
            assert_eq!(row.lambda2_union, lambda2(tr.union_graph()));
            rows.push(row);
        }
        assert!(all_live_ticks > 100);
        assert!(rows.last().is_some_and(|r| r.lambda2_union > 0.0));
        assert_eq!(tr.dropped_edges(), expect_dropped);

        // Independent trapezoid sum over the returned rows.
        assert_eq!(rows[0].attentional_work, 0.0);
        let mut w = 0.0;
        for k in 1..rows.len() {
            let (a, b) = (&rows[k - 1], &rows[k]);
            w += (b.t - a.t) * (a.lambda2_union + b.lambda2_union) / 2.0;
            assert!((rows[k].attentional_work - w).abs() <= 1e-9 * w.max(1.0));
        }
    }

    #[test]
    fn rows_carry_heading_metrics_and_union_ignores_outsiders() {
        let mut tr = Tracker::new(&[1, 2, 3], EdgeWeight::Coupling);
        let poses = [pose(1, 0, 0.5), pose(2, 0, 0.5), pose(9, 0, 0.5)];
        let reports = [edge_report(1, 0, 2, 1.0), edge_report(9, 0, 1, 1.0)];
        let row = tr.observe(0, 0.0, &poses, &reports);
        // G(t): live {1, 2, 9}, edges 1–2 and 9–1: a path, λ₂ = 1.
        assert!((row.lambda2 - 1.0).abs() < 1e-9);
        // G∪ over {1, 2, 3}: only 1–2, node 3 isolated.
        assert_eq!(row.lambda2_union, 0.0);
        assert_eq!(tr.dropped_edges(), 1);
        assert!((row.polarisation - 1.0).abs() < 1e-12);
        assert!((row.mean_heading - 0.5).abs() < 1e-12);
        assert!(row.heading_variance < 1e-20);
        assert!(row.circular_variance.abs() < 1e-12);
    }

    #[test]
    fn switch_counts_and_dwell_time() {
        let stmd = |target: Option<AgentId>, switched: bool| {
            Some(StmdReport { peak_flow: 0.0, bearing: 0.0, candidate: target, target, switched, tokens: 0.0 })
        };
        let rep =
            |agent: AgentId, tick: u64, s: Option<StmdReport>| AttentionReport { agent, tick, edges: vec![], stmd: s };
        let mut tr = Tracker::new(&[3, 1, 2], EdgeWeight::Coupling);
        let poses = [pose(1, 0, 0.0), pose(2, 0, 0.0), pose(3, 0, 0.0)];
        // (t, reports): agent 1 switches at t = 1 and t = 3; agent 2 never (last target 3);
        // agent 3 switches once at t = 2 then reports no STMD (target unchanged).
        let seq: Vec<(f64, Vec<AttentionReport>)> = vec![
            (0.5, vec![rep(1, 0, stmd(Some(2), false)), rep(2, 0, stmd(None, false))]),
            (1.0, vec![rep(1, 1, stmd(Some(3), true)), rep(2, 1, stmd(Some(1), false))]),
            (2.0, vec![rep(3, 2, stmd(Some(1), true)), rep(2, 2, stmd(Some(3), false))]),
            (3.0, vec![rep(1, 3, stmd(Some(2), true)), rep(3, 3, None), rep(7, 3, stmd(Some(1), true))]),
            (4.5, vec![rep(1, 4, stmd(Some(2), false))]),
        ];
        for (k, (t, reports)) in seq.iter().enumerate() {
            tr.observe(k as u64, *t, &poses, reports);
        }
        let elapsed = 4.5 - 0.5;
        assert_eq!(
            tr.agent_summaries(),
            vec![
                AgentSummary { agent: 1, switches: 2, average_dwell_time: Some(elapsed / 2.0), final_target: Some(2) },
                AgentSummary { agent: 2, switches: 0, average_dwell_time: None, final_target: Some(3) },
                AgentSummary { agent: 3, switches: 1, average_dwell_time: Some(elapsed), final_target: Some(1) },
            ]
        );
    }

    #[test]
    fn incremental_components_match_a_search_of_the_union_graph() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 300;
        let ids: Vec<AgentId> = (0..n).collect();
        let mut tr = Tracker::new(&ids, EdgeWeight::Coupling);
        let poses: Vec<Pose> = ids.iter().map(|&a| pose(a, 0, 0.0)).collect();
        let mut connected_at = None;
        for tick in 0..400 {
            let mut reports = Vec::new();
            for a in 0..n {
                let j = rng.random_range(0..n);
                if rng.random_bool(0.01) {
                    reports.push(edge_report(a, tick, j, 1.0));
                }
            }
            let row = tr.observe(tick, tick as f64, &poses, &reports);
            assert_eq!(tr.parts.count(), tr.union_graph().components(), "tick {tick}");
            if tr.parts.count() == 1 && connected_at.is_none() {
                connected_at = Some(tick);
            }
            assert_eq!(row.lambda2_union > 0.0, tr.parts.count() == 1, "tick {tick}");
        }
        assert!(connected_at.is_some(), "the union never connected: the test saw only one side");
    }
}
