//! Undirected weighted interaction graphs, their Laplacian and λ₂ (algebraic connectivity).

use nalgebra::DMatrix;
use stmr_proto::{AgentId, AttentionReport};

/// Maps agent ids to dense node indices `0..len()` (ids sorted ascending, duplicates removed).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NodeIndex {
    ids: Vec<AgentId>,
}

impl NodeIndex {
    /// Builds the index from any slice of ids (sorted and deduplicated here).
    #[must_use]
    pub fn new(ids: &[AgentId]) -> Self {
        let mut ids = ids.to_vec();
        ids.sort_unstable();
        ids.dedup();
        Self { ids }
    }

    /// Dense index of `id`, if present (binary search).
    #[must_use]
    pub fn get(&self, id: AgentId) -> Option<usize> {
        self.ids.binary_search(&id).ok()
    }

    /// Number of nodes.
    #[must_use]
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True when the index has no nodes.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The ids in index order (ascending).
    #[must_use]
    pub fn ids(&self) -> &[AgentId] {
        &self.ids
    }
}

/// Undirected weighted graph on nodes `0..n`: dense symmetric n×n weights, zero diagonal,
/// all weights finite and ≥ 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    n: usize,
    w: Vec<f64>,
}

impl Graph {
    /// The empty (edgeless) graph on `n` nodes.
    #[must_use]
    pub fn new(n: usize) -> Self {
        Self { n, w: vec![0.0; n * n] }
    }

    /// Number of nodes.
    #[must_use]
    pub fn n(&self) -> usize {
        self.n
    }

    /// Weight of edge {i, j} (0 when absent, and on the diagonal). Panics if out of range.
    #[must_use]
    pub fn weight(&self, i: usize, j: usize) -> f64 {
        self.w[i * self.n + j]
    }

    /// Sets w_ij = w_ji = max(current, w). Ignored when i == j or w is not finite.
    /// Panics if i or j is out of range.
    pub fn set_max(&mut self, i: usize, j: usize, w: f64) {
        self.raise(i, j, w);
    }

    /// [`Graph::set_max`], returning true when the weight increased.
    pub(crate) fn raise(&mut self, i: usize, j: usize, w: f64) -> bool {
        let n = self.n;
        assert!(i < n && j < n, "node index out of range");
        if i == j || !w.is_finite() || w <= self.w[i * n + j] {
            return false;
        }
        self.w[i * n + j] = w;
        self.w[j * n + i] = w;
        true
    }

    /// Weighted degree d_i = Σ_j w_ij. Panics if out of range.
    #[must_use]
    pub fn degree(&self, i: usize) -> f64 {
        self.w[i * self.n..(i + 1) * self.n].iter().sum()
    }

    /// Element-wise max with `other` (same n; panics otherwise). Returns true if any entry
    /// increased.
    pub fn union_with(&mut self, other: &Graph) -> bool {
        assert_eq!(self.n, other.n, "union of graphs of different sizes");
        let mut changed = false;
        for (a, &b) in self.w.iter_mut().zip(&other.w) {
            if b > *a {
                *a = b;
                changed = true;
            }
        }
        changed
    }

    /// Laplacian L = D − W.
    #[must_use]
    pub fn laplacian(&self) -> DMatrix<f64> {
        let n = self.n;
        let deg: Vec<f64> = (0..n).map(|i| self.degree(i)).collect();
        DMatrix::from_fn(n, n, |i, j| if i == j { deg[i] } else { -self.w[i * n + j] })
    }

    /// True when every node is reachable from node 0 over positive-weight edges
    /// (true for n ≤ 1).
    #[must_use]
    pub fn is_connected(&self) -> bool {
        let n = self.n;
        if n <= 1 {
            return true;
        }
        let mut seen = vec![false; n];
        let mut stack = vec![0usize];
        seen[0] = true;
        let mut count = 1;
        while let Some(i) = stack.pop() {
            let row = &self.w[i * n..(i + 1) * n];
            for (j, &w) in row.iter().enumerate() {
                if w > 0.0 && !seen[j] {
                    seen[j] = true;
                    count += 1;
                    stack.push(j);
                }
            }
        }
        count == n
    }
}

/// λ₂: second-smallest eigenvalue of the Laplacian (algebraic connectivity).
///
/// Returns 0.0 for n ≤ 1, and exactly 0.0 without an eigen-solve when the graph is
/// disconnected. Otherwise the eigenvalues come from nalgebra's symmetric eigen-solver
/// (`symmetric_eigenvalues`, the `SymmetricEigen` algorithm without eigenvectors; its output is
/// unsorted, so it is sorted here). A connected graph has λ₂ > 0, so a negative result can only
/// be rounding and is clamped to 0.0.
#[must_use]
pub fn lambda2(g: &Graph) -> f64 {
    if g.n() <= 1 || !g.is_connected() {
        return 0.0;
    }
    let mut ev: Vec<f64> = g.laplacian().symmetric_eigenvalues().iter().copied().collect();
    ev.sort_unstable_by(f64::total_cmp);
    ev[1].max(0.0)
}

/// Builds the underlying undirected graph of `reports` on the nodes of `index`:
/// each directed edge agent → neighbour of weight a gives w_ij = max(a_ij, a_ji) (max over
/// repeats too).
///
/// Edges whose reporting agent or neighbour is not in `index` are ignored and added to
/// `*dropped` (one per directed edge). Self-edges and non-finite or non-positive weights add
/// nothing and are not counted.
#[must_use]
pub fn from_reports(index: &NodeIndex, reports: &[AttentionReport], dropped: &mut usize) -> Graph {
    let mut g = Graph::new(index.len());
    for r in reports {
        let a = index.get(r.agent);
        for e in &r.edges {
            match (a, index.get(e.neighbour)) {
                (Some(i), Some(j)) => g.set_max(i, j, e.weight),
                _ => *dropped += 1,
            }
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;
    use stmr_proto::AttentionEdge;

    const TOL: f64 = 1e-9;

    fn path(n: usize) -> Graph {
        let mut g = Graph::new(n);
        for i in 1..n {
            g.set_max(i - 1, i, 1.0);
        }
        g
    }

    fn complete(n: usize, w: f64) -> Graph {
        let mut g = Graph::new(n);
        for i in 0..n {
            for j in 0..i {
                g.set_max(i, j, w);
            }
        }
        g
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= TOL * b.abs().max(1.0)
    }

    #[test]
    fn closed_forms() {
        for n in 2..=30usize {
            let nf = n as f64;
            let l = lambda2(&path(n));
            let want = 2.0 * (1.0 - (PI / nf).cos());
            assert!(close(l, want), "path {n}: {l} vs {want}");

            let l = lambda2(&complete(n, 1.0));
            assert!(close(l, nf), "complete {n}: {l}");
            for w in [0.25, 0.7, 3.0] {
                let l = lambda2(&complete(n, w));
                assert!(close(l, nf * w), "complete {n} w {w}: {l}");
            }

            if n >= 3 {
                let mut c = path(n);
                c.set_max(n - 1, 0, 1.0);
                let l = lambda2(&c);
                let want = 2.0 * (1.0 - (2.0 * PI / nf).cos());
                assert!(close(l, want), "cycle {n}: {l} vs {want}");

                let mut s = Graph::new(n);
                for i in 1..n {
                    s.set_max(0, i, 1.0);
                }
                let l = lambda2(&s);
                assert!(close(l, 1.0), "star {n}: {l}");

                // Two components: a path on k nodes and a complete graph on the rest.
                let k = n / 2;
                let mut d = Graph::new(n);
                for i in 1..k {
                    d.set_max(i - 1, i, 1.0);
                }
                for i in k..n {
                    for j in k..i {
                        d.set_max(i, j, 2.0);
                    }
                }
                assert_eq!(lambda2(&d), 0.0, "two components {n}");

                // Isolated node: K_{n−1} on 1..n.
                let mut iso = Graph::new(n);
                for i in 1..n {
                    for j in 1..i {
                        iso.set_max(i, j, 1.0);
                    }
                }
                assert_eq!(lambda2(&iso), 0.0, "isolated {n}");
            }
        }
        assert_eq!(lambda2(&Graph::new(0)), 0.0);
        assert_eq!(lambda2(&Graph::new(1)), 0.0);
        assert_eq!(lambda2(&Graph::new(2)), 0.0);
    }

    #[test]
    fn graph_basics() {
        let mut g = Graph::new(3);
        g.set_max(0, 1, 0.5);
        g.set_max(1, 0, 0.2);
        g.set_max(2, 2, 9.0);
        g.set_max(1, 2, f64::NAN);
        assert_eq!(g.weight(0, 1), 0.5);
        assert_eq!(g.weight(1, 0), 0.5);
        assert_eq!(g.weight(2, 2), 0.0);
        assert_eq!(g.weight(1, 2), 0.0);
        assert_eq!(g.degree(1), 0.5);
        let mut h = Graph::new(3);
        h.set_max(1, 2, 1.5);
        h.set_max(0, 1, 0.1);
        assert!(g.union_with(&h));
        assert!(!g.union_with(&h));
        assert_eq!(g.weight(0, 1), 0.5);
        assert_eq!(g.weight(2, 1), 1.5);
        let l = g.laplacian();
        assert_eq!(l[(1, 1)], 2.0);
        assert_eq!(l[(0, 1)], -0.5);
        assert_eq!(l[(2, 0)], 0.0);
        for i in 0..3 {
            assert!(l.row(i).sum().abs() < 1e-15);
        }
    }

    fn report(agent: AgentId, edges: &[(AgentId, f64)]) -> AttentionReport {
        AttentionReport {
            agent,
            tick: 0,
            edges: edges.iter().map(|&(neighbour, weight)| AttentionEdge { neighbour, weight }).collect(),
            stmd: None,
        }
    }

    #[test]
    fn from_reports_symmetrises_and_drops_unknown() {
        let index = NodeIndex::new(&[7, 3, 5, 3]);
        assert_eq!(index.ids(), &[3, 5, 7]);
        assert_eq!(index.get(5), Some(1));
        assert_eq!(index.get(4), None);
        let reports = vec![
            report(3, &[(7, 0.3), (99, 1.0)]),
            report(7, &[(3, 0.7)]),
            report(42, &[(5, 1.0), (3, 2.0)]),
            report(5, &[(5, 4.0)]),
        ];
        let mut dropped = 0;
        let g = from_reports(&index, &reports, &mut dropped);
        assert_eq!(dropped, 3);
        assert_eq!(g.n(), 3);
        assert_eq!(g.weight(0, 2), 0.7);
        assert_eq!(g.weight(2, 0), 0.7);
        assert_eq!(g.weight(0, 1), 0.0);
        assert_eq!(g.weight(1, 1), 0.0);
        assert_eq!(g.weight(1, 2), 0.0);
    }
}
