//! Undirected weighted interaction graphs, their Laplacian and λ₂ (algebraic connectivity).

use std::collections::HashMap;

use nalgebra::DMatrix;
use stmr_proto::{AgentId, AttentionReport, EdgeWeight};

mod sparse;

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

/// Graphs of up to this many nodes keep their weights as a dense n×n matrix (at most 32 MiB);
/// larger ones keep only the positive weights, in a map looked up by pair (a tick graph of
/// 10,000 agents would otherwise take 800 MB).
pub const DENSE_MAX_NODES: usize = 2048;

/// Undirected weighted graph on nodes `0..n`: symmetric weights, zero diagonal, all weights
/// finite and ≥ 0, plus the adjacency lists of the positive weights (so that connectivity,
/// unions and the sparse λ₂ cost O(n + edges), not O(n²)).
///
/// Equality compares the weights only (not the order in which edges were added).
#[derive(Debug, Clone)]
pub struct Graph {
    n: usize,
    w: Weights,
    /// Neighbours j of each node i with w_ij > 0, in insertion order.
    adj: Vec<Vec<usize>>,
}

/// Where the weights live: dense rows, or a map from each pair (i < j) to its positive weight
/// (only looked up, never iterated: iteration goes through the adjacency lists).
#[derive(Debug, Clone)]
enum Weights {
    Dense(Vec<f64>),
    Sparse(HashMap<(u32, u32), f64>),
}

impl PartialEq for Graph {
    fn eq(&self, other: &Self) -> bool {
        self.n == other.n
            && self.edge_count() == other.edge_count()
            && self
                .adj
                .iter()
                .enumerate()
                .all(|(i, nbrs)| nbrs.iter().all(|&j| self.weight(i, j) == other.weight(i, j)))
    }
}

/// The map key of pair {i, j}; node counts of sparse graphs fit in u32 (frames hold at most
/// MAX_AGENTS poses, and `Graph::new` checks).
#[allow(clippy::cast_possible_truncation)]
fn pair(i: usize, j: usize) -> (u32, u32) {
    (i.min(j) as u32, i.max(j) as u32)
}

impl Graph {
    /// The empty (edgeless) graph on `n` nodes. Panics when n does not fit in u32.
    #[must_use]
    pub fn new(n: usize) -> Self {
        let w = if n <= DENSE_MAX_NODES {
            Weights::Dense(vec![0.0; n * n])
        } else {
            assert!(u32::try_from(n).is_ok(), "graph of {n} nodes");
            Weights::Sparse(HashMap::new())
        };
        Self { n, w, adj: vec![Vec::new(); n] }
    }

    /// Number of nodes.
    #[must_use]
    pub fn n(&self) -> usize {
        self.n
    }

    /// Weight of edge {i, j} (0 when absent, and on the diagonal). Panics if out of range.
    #[must_use]
    pub fn weight(&self, i: usize, j: usize) -> f64 {
        assert!(i < self.n && j < self.n, "node index out of range");
        match &self.w {
            Weights::Dense(w) => w[i * self.n + j],
            Weights::Sparse(m) => m.get(&pair(i, j)).copied().unwrap_or(0.0),
        }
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
        let old = self.weight(i, j);
        if i == j || !w.is_finite() || w <= old {
            return false;
        }
        if old == 0.0 {
            self.adj[i].push(j);
            self.adj[j].push(i);
        }
        match &mut self.w {
            Weights::Dense(m) => {
                m[i * n + j] = w;
                m[j * n + i] = w;
            }
            Weights::Sparse(m) => {
                m.insert(pair(i, j), w);
            }
        }
        true
    }

    /// Row i of the weights (w_i0 … w_i,n−1), when they are dense. Panics if out of range.
    pub(crate) fn dense_row(&self, i: usize) -> Option<&[f64]> {
        match &self.w {
            Weights::Dense(w) => Some(&w[i * self.n..(i + 1) * self.n]),
            Weights::Sparse(_) => None,
        }
    }

    /// The neighbours of node i (positive weight), in insertion order. Panics if out of range.
    pub(crate) fn neighbours(&self, i: usize) -> &[usize] {
        &self.adj[i]
    }

    /// Number of edges (unordered pairs with positive weight).
    #[must_use]
    pub fn edge_count(&self) -> usize {
        self.adj.iter().map(Vec::len).sum::<usize>() / 2
    }

    /// Weighted degree d_i = Σ_j w_ij, summed in increasing j (bitwise the same whichever way
    /// the weights are stored). Panics if out of range.
    #[must_use]
    pub fn degree(&self, i: usize) -> f64 {
        match self.dense_row(i) {
            Some(row) => row.iter().sum(),
            None => {
                let mut nbrs = self.adj[i].clone();
                nbrs.sort_unstable();
                nbrs.iter().map(|&j| self.weight(i, j)).sum()
            }
        }
    }

    /// Element-wise max with `other` (same n; panics otherwise). Returns true if any entry
    /// increased. O(edges of `other`).
    pub fn union_with(&mut self, other: &Graph) -> bool {
        assert_eq!(self.n, other.n, "union of graphs of different sizes");
        let mut changed = false;
        for (i, nbrs) in other.adj.iter().enumerate() {
            for &j in nbrs {
                if j > i {
                    changed |= self.raise(i, j, other.weight(i, j));
                }
            }
        }
        changed
    }

    /// Laplacian L = D − W.
    #[must_use]
    pub fn laplacian(&self) -> DMatrix<f64> {
        let n = self.n;
        let deg: Vec<f64> = (0..n).map(|i| self.degree(i)).collect();
        DMatrix::from_fn(n, n, |i, j| if i == j { deg[i] } else { -self.weight(i, j) })
    }

    /// True when every node is reachable from every other over positive-weight edges
    /// (true for n ≤ 1). O(n + edges).
    #[must_use]
    pub fn is_connected(&self) -> bool {
        self.components() <= 1
    }

    /// Number of connected components over positive-weight edges (0 for the empty graph; an
    /// isolated node is a component of its own). O(n + edges).
    #[must_use]
    pub fn components(&self) -> usize {
        let mut seen = vec![false; self.n];
        let mut stack = Vec::new();
        let mut count = 0;
        for start in 0..self.n {
            if seen[start] {
                continue;
            }
            count += 1;
            seen[start] = true;
            stack.push(start);
            while let Some(i) = stack.pop() {
                for &j in &self.adj[i] {
                    if !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        count
    }

    /// The proximity graph of planar `points`: nodes i and j linked (weight 1) when their
    /// distance is at most `link`.
    #[must_use]
    pub fn proximity(points: &[(f64, f64)], link: f64) -> Self {
        let mut g = Self::new(points.len());
        for (i, a) in points.iter().enumerate() {
            for (j, b) in points.iter().enumerate().skip(i + 1) {
                if (a.0 - b.0).hypot(a.1 - b.1) <= link {
                    g.set_max(i, j, 1.0);
                }
            }
        }
        g
    }
}

/// Node count from which [`lambda2`] uses the sparse solver ([`lambda2_sparse`]) instead of the
/// dense one ([`lambda2_dense`]).
///
/// Measured (`benches/lambda2.rs`, `dense-vs-sparse`, 2-core Xeon VM): on a connected
/// STMR-like tick graph the sparse solver is faster from n = 100 on (0.18 vs 0.51 ms); on a
/// dense 200-tick union graph the two break even near n = 160 (150: 1.41 vs 1.33 ms; 200:
/// 1.69 vs 2.60 ms), and the gap widens fast (500: 8.4 vs 29 ms). Below 200 the dense solver
/// costs at most ~2.7 ms whatever the graph and has no convergence to fail, so it is kept
/// there; from 200 on the sparse one wins on every graph measured.
pub const SPARSE_THRESHOLD: usize = 200;

/// λ₂: second-smallest eigenvalue of the Laplacian (algebraic connectivity).
///
/// Returns 0.0 for n ≤ 1, and exactly 0.0 without an eigen-solve when the graph is
/// disconnected. Otherwise the dense solver ([`lambda2_dense`]) for n < [`SPARSE_THRESHOLD`]
/// and the sparse one ([`lambda2_sparse`]) from there on; the two agree to 1e-8 (tests). A
/// connected graph has λ₂ > 0, so a negative result can only be rounding and is clamped to 0.0.
#[must_use]
pub fn lambda2(g: &Graph) -> f64 {
    if g.n() <= 1 || !g.is_connected() {
        return 0.0;
    }
    if g.n() < SPARSE_THRESHOLD { dense_lambda2(g) } else { sparse_lambda2(g) }
}

/// λ₂ by the dense solver, whatever n: every eigenvalue of L from nalgebra's symmetric
/// eigen-solver (`symmetric_eigenvalues`, the `SymmetricEigen` algorithm without eigenvectors;
/// its output is unsorted, so it is sorted here). O(n³). 0.0 for n ≤ 1 and exactly 0.0 for a
/// disconnected graph, like [`lambda2`].
#[must_use]
pub fn lambda2_dense(g: &Graph) -> f64 {
    if g.n() <= 1 || !g.is_connected() {
        return 0.0;
    }
    dense_lambda2(g)
}

/// λ₂ by the sparse solver, whatever n: Lanczos with full reorthogonalisation on 1⊥ over the
/// nonzero weights, on one of two operators whose largest eigenvalue gives λ₂ — shift-invert
/// L⁺ (faer sparse Cholesky of the grounded Laplacian; first choice for graphs with at most
/// 32 edges per node on average, fast even when λ₂ is tiny and crowded) or M = c·I − L with
/// c = 2·max weighted degree + 1 (first choice for denser graphs; λ₂ = c − its top eigenvalue
/// on 1⊥); each is the fallback of the other.
///
/// 0.0 for n ≤ 1 and exactly 0.0 for a disconnected graph, like [`lambda2`]. The result is
/// accepted only if its Ritz vector x (unit, ⟂ 1) passes ‖Lx − λ₂x‖ ≤ 1e-9 (relative 1e-13·c
/// once c > 10⁴), so it is within that of an eigenvalue of L. Falls back to the dense solver
/// when n < [`SPARSE_MIN_NODES`], and when neither operator converges within its step budget
/// or passes that check; it never panics.
#[must_use]
pub fn lambda2_sparse(g: &Graph) -> f64 {
    if g.n() <= 1 || !g.is_connected() {
        return 0.0;
    }
    sparse_lambda2(g)
}

/// The dense solve, connectivity not checked.
fn dense_lambda2(g: &Graph) -> f64 {
    let mut ev: Vec<f64> = g.laplacian().symmetric_eigenvalues().iter().copied().collect();
    ev.sort_unstable_by(f64::total_cmp);
    ev.get(1).map_or(0.0, |&l| l.max(0.0))
}

/// The sparse solve (dense when refused), connectivity not checked.
fn sparse_lambda2(g: &Graph) -> f64 {
    sparse::lambda2(g).unwrap_or_else(|| dense_lambda2(g))
}

/// Smallest n for which [`lambda2_sparse`] runs the sparse solver (below it, it is dense).
pub const SPARSE_MIN_NODES: usize = sparse::MIN_NODES;

// The dispatcher never sends a graph to the sparse solver that it would refuse.
const _: () = assert!(SPARSE_THRESHOLD >= SPARSE_MIN_NODES);

/// Whether the graph [`from_reports`] would build is connected (true for at most one node),
/// found without building it: in O(n + edges), where the graph itself takes O(n²) below
/// [`DENSE_MAX_NODES`]. `*dropped` counts exactly what [`from_reports`] counts.
#[must_use]
pub fn reports_connect(index: &NodeIndex, reports: &[AttentionReport], w: EdgeWeight, dropped: &mut usize) -> bool {
    let n = index.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parts = n;
    for r in reports {
        let a = index.get(r.agent);
        for e in &r.edges {
            match (a, index.get(e.neighbour)) {
                (Some(i), Some(j)) => {
                    // What `set_max` ignores joins nothing.
                    let weight = e.weight_under(w);
                    if i == j || !weight.is_finite() || weight <= 0.0 {
                        continue;
                    }
                    let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                    if ri != rj {
                        parent[ri] = rj;
                        parts -= 1;
                    }
                }
                _ => *dropped += 1,
            }
        }
    }
    parts <= 1
}

/// Builds the underlying undirected graph of `reports` on the nodes of `index`, under the edge
/// weight `w`: each directed edge agent → neighbour of weight a gives w_ij = max(a_ij, a_ji)
/// (max over repeats too).
///
/// Edges whose reporting agent or neighbour is not in `index` are ignored and added to
/// `*dropped` (one per directed edge). Self-edges and non-finite or non-positive weights add
/// nothing and are not counted.
#[must_use]
pub fn from_reports(index: &NodeIndex, reports: &[AttentionReport], w: EdgeWeight, dropped: &mut usize) -> Graph {
    let mut g = Graph::new(index.len());
    for r in reports {
        let a = index.get(r.agent);
        for e in &r.edges {
            match (a, index.get(e.neighbour)) {
                (Some(i), Some(j)) => g.set_max(i, j, e.weight_under(w)),
                _ => *dropped += 1,
            }
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;
    use stmr_proto::AttentionEdge;

    const TOL: f64 = 1e-9;

    #[test]
    fn components_of_known_graphs() {
        assert_eq!(Graph::new(0).components(), 0);
        assert_eq!(Graph::new(4).components(), 4);
        assert_eq!(path(6).components(), 1);
        assert_eq!(complete(5, 0.5).components(), 1);
        // Two triangles and an isolated node, edges added in scrambled order.
        let mut g = Graph::new(7);
        for (i, j) in [(4, 5), (0, 1), (6, 4), (2, 0), (1, 2), (5, 6)] {
            g.set_max(i, j, 1.0);
        }
        assert_eq!((g.components(), g.is_connected()), (3, false));
        g.set_max(2, 3, 1.0);
        g.set_max(3, 4, 1.0);
        assert_eq!((g.components(), g.is_connected()), (1, true));
        // Zero and non-finite weights are no edges.
        let mut h = Graph::new(2);
        h.set_max(0, 1, 0.0);
        h.set_max(0, 1, f64::NAN);
        assert_eq!(h.components(), 2);
    }

    #[test]
    fn components_of_known_proximity_configurations() {
        // Two clusters 5 m apart plus a loner; a chain whose links are each within range.
        let pts = [(0.0, 0.0), (0.5, 0.0), (5.0, 0.0), (5.4, 0.3), (20.0, 20.0)];
        assert_eq!(Graph::proximity(&pts, 1.0).components(), 3);
        assert_eq!(Graph::proximity(&pts, 100.0).components(), 1);
        assert_eq!(Graph::proximity(&pts, 0.1).components(), 5);
        let chain: Vec<(f64, f64)> = (0..10).map(|i| (0.9 * f64::from(i), 0.0)).collect();
        assert_eq!(Graph::proximity(&chain, 1.0).components(), 1);
        assert_eq!(Graph::proximity(&[], 1.0).components(), 0);
        // Exactly at the link distance counts as linked.
        assert_eq!(Graph::proximity(&[(0.0, 0.0), (3.0, 4.0)], 5.0).components(), 1);
    }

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

    /// Random connected weighted graph: a spanning path in random order (so it is connected)
    /// plus each other pair with probability `p`; weights u⁴ for u uniform in (0, 1], so they
    /// span several orders of magnitude.
    fn random_connected(rng: &mut ChaCha8Rng, n: usize, p: f64) -> Graph {
        let mut g = Graph::new(n);
        let order = permutation(rng, n);
        for k in 1..n {
            g.set_max(order[k - 1], order[k], weight(rng));
        }
        for i in 0..n {
            for j in 0..i {
                if rng.random_range(0.0..1.0) < p {
                    g.set_max(i, j, weight(rng));
                }
            }
        }
        g
    }

    /// STMR-like: every node attends to one random other node, plus a spanning path in random
    /// order so it is connected.
    fn stmr_like(rng: &mut ChaCha8Rng, n: usize) -> Graph {
        let mut g = Graph::new(n);
        let order = permutation(rng, n);
        for k in 1..n {
            g.set_max(order[k - 1], order[k], weight(rng));
        }
        for i in 0..n {
            let mut j = rng.random_range(0..n - 1);
            if j >= i {
                j += 1;
            }
            g.set_max(i, j, weight(rng));
        }
        g
    }

    fn weight(rng: &mut ChaCha8Rng) -> f64 {
        (1.0 - rng.random_range(0.0..1.0f64)).powi(4)
    }

    fn permutation(rng: &mut ChaCha8Rng, n: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        order
    }

    /// Absolute agreement required between the dense and the sparse solver.
    const AGREE: f64 = 1e-8;

    /// Dense vs sparse (which must not fall back), and vs each sparse operator on its own
    /// (either may give up: shift-invert when the factor fills in, the shifted operator on a
    /// poorly separated λ₂). Returns which of (shift-invert, shifted) answered.
    fn assert_agree(g: &Graph, what: &str) -> (bool, bool) {
        let dense = lambda2_dense(g);
        let sparse = sparse::lambda2(g).unwrap_or_else(|| panic!("{what}: sparse solver refused"));
        let diff = (dense - sparse).abs();
        assert!(diff <= AGREE, "{what}: dense {dense} sparse {sparse} diff {diff:e}");
        assert_eq!(lambda2_sparse(g), sparse, "{what}");
        let si = sparse::lambda2_with(g, sparse::Strategy::ShiftInvert);
        if let Some(si) = si {
            assert!((dense - si).abs() <= AGREE, "{what}: dense {dense} shift-invert {si}");
        }
        let sh = sparse::lambda2_with(g, sparse::Strategy::Shifted);
        if let Some(sh) = sh {
            assert!((dense - sh).abs() <= AGREE, "{what}: dense {dense} shifted {sh}");
        }
        (si.is_some(), sh.is_some())
    }

    #[test]
    fn sparse_agrees_with_dense_on_random_graphs() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x01a3_bda2);
        let mut answered = Vec::new();
        for (n, p) in [
            (65, 0.0),
            (65, 0.05),
            (65, 1.0),
            (66, 0.5),
            (80, 0.02),
            (127, 0.1),
            (200, 0.01),
            (257, 0.3),
            (400, 0.005),
            (600, 0.05),
        ] {
            let g = random_connected(&mut rng, n, p);
            assert!(g.is_connected());
            answered.push(assert_agree(&g, &format!("random n {n} p {p}")));
        }
        // Both operators are exercised on their own.
        assert!(answered.iter().filter(|a| a.0).count() >= 5, "{answered:?}");
        assert!(answered.iter().filter(|a| a.1).count() >= 5, "{answered:?}");
    }

    #[test]
    fn sparse_agrees_with_dense_on_stmr_like_graphs() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x57_4d52);
        for n in [65, 70, 100, 150, 256, 333, 600] {
            let g = stmr_like(&mut rng, n);
            assert!(assert_agree(&g, &format!("stmr-like n {n}")).0);
            // A union of 20 such ticks: denser.
            let mut u = g.clone();
            for _ in 0..20 {
                u.union_with(&stmr_like(&mut rng, n));
            }
            assert_agree(&u, &format!("stmr-like union n {n}"));
        }
    }

    /// Hard cases for Krylov methods: two dense clusters joined by a 1e-6 edge (λ₂ ≈ 1e-6,
    /// crowded below a large spectrum), and spatial (random geometric) graphs like the union
    /// graph of a swarm attending to its neighbours.
    #[test]
    fn sparse_agrees_with_dense_on_hard_graphs() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xb1d6e);
        for n in [90, 301] {
            let h = n / 2;
            let mut g = Graph::new(n);
            for i in 0..n {
                for j in 0..i {
                    if (i < h) == (j < h) && rng.random_range(0.0..1.0) < 0.3 {
                        g.set_max(i, j, weight(&mut rng));
                    }
                }
            }
            for i in (1..n).filter(|&i| i != h) {
                g.set_max(i - 1, i, 1e-3);
            }
            g.set_max(0, n - 1, 1e-6);
            assert!(assert_agree(&g, &format!("two clusters n {n}")).0);
        }
        for (n, k) in [(250, 1.5), (250, 6.0), (400, 3.0)] {
            let pts: Vec<(f64, f64)> =
                (0..n).map(|_| (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0))).collect();
            let r = k / (n as f64).sqrt();
            let mut g = path(n);
            for i in 0..n {
                for j in 0..i {
                    let (dx, dy) = (pts[i].0 - pts[j].0, pts[i].1 - pts[j].1);
                    if dx * dx + dy * dy < r * r {
                        g.set_max(i, j, weight(&mut rng));
                    }
                }
            }
            assert!(assert_agree(&g, &format!("geometric n {n} k {k}")).0);
        }
    }

    #[test]
    fn sparse_closed_forms_and_dispatch() {
        let n = 300;
        assert!(n >= SPARSE_THRESHOLD);
        let nf = n as f64;
        let check = |g: &Graph, want: f64, what: &str| {
            let s = sparse::lambda2(g).unwrap_or_else(|| panic!("{what}: sparse solver refused"));
            assert!((s - want).abs() <= AGREE, "{what}: sparse {s} vs {want}");
            assert_eq!(lambda2(g), s, "{what}: dispatcher");
        };
        let p = path(n);
        check(&p, 2.0 * (1.0 - (PI / nf).cos()), "path");
        let mut c = path(n);
        c.set_max(n - 1, 0, 1.0);
        check(&c, 2.0 * (1.0 - (2.0 * PI / nf).cos()), "cycle");
        check(&complete(n, 1.0), nf, "complete");
        check(&complete(n, 0.3), 0.3 * nf, "complete w 0.3");
        let mut s = Graph::new(n);
        for i in 1..n {
            s.set_max(0, i, 1.0);
        }
        check(&s, 1.0, "star");

        // Larger, sparse path only (no dense reference needed).
        let big = 1000;
        let bf = big as f64;
        check(&path(big), 2.0 * (1.0 - (PI / bf).cos()), "path 1000");
        let mut cb = path(big);
        cb.set_max(big - 1, 0, 1.0);
        check(&cb, 2.0 * (1.0 - (2.0 * PI / bf).cos()), "cycle 1000");
        let mut sb = Graph::new(big);
        for i in 1..big {
            sb.set_max(0, i, 1.0);
        }
        check(&sb, 1.0, "star 1000");

        // Disconnected large graphs: exactly 0.0 from the dispatcher.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let full = random_connected(&mut rng, n, 0.05);
        let mut d = Graph::new(n);
        for i in (0..n).filter(|&i| i != 17) {
            for j in (0..i).filter(|&j| j != 17) {
                d.set_max(i, j, full.weight(i, j));
            }
        }
        assert!(d.edge_count() > n);
        assert_eq!(lambda2(&d), 0.0);
        let mut two = Graph::new(n);
        for i in 1..n {
            if i != n / 2 {
                two.set_max(i - 1, i, 1.0);
            }
        }
        assert_eq!(lambda2(&two), 0.0);
        assert_eq!(lambda2_sparse(&two), 0.0);
        assert_eq!(lambda2_dense(&two), 0.0);
    }

    #[test]
    fn sparse_small_n_falls_back_to_dense() {
        for n in [0, 1, 2, 10, SPARSE_MIN_NODES - 1] {
            let g = path(n);
            assert!(sparse::lambda2(&g).is_none());
            assert_eq!(lambda2_sparse(&g), lambda2_dense(&g), "n {n}");
        }
    }

    #[test]
    fn adjacency_tracks_weights_and_order_does_not_matter() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 120;
        let mut edges: Vec<(usize, usize, f64)> =
            (0..600).map(|_| (rng.random_range(0..n), rng.random_range(0..n), weight(&mut rng))).collect();
        let mut a = Graph::new(n);
        for &(i, j, w) in &edges {
            a.set_max(i, j, w);
        }
        edges.reverse();
        let mut b = Graph::new(n);
        let mut c = Graph::new(n);
        for (k, &(i, j, w)) in edges.iter().enumerate() {
            if k % 2 == 0 { b.set_max(j, i, w) } else { c.set_max(i, j, w) }
        }
        assert!(b.union_with(&c));
        assert!(!b.union_with(&c));
        assert_eq!(a, b);
        for g in [&a, &b] {
            let mut count = 0;
            for i in 0..n {
                let mut nb = g.neighbours(i).to_vec();
                nb.sort_unstable();
                let want: Vec<usize> = (0..n).filter(|&j| g.weight(i, j) > 0.0).collect();
                assert_eq!(nb, want, "node {i}");
                count += want.len();
            }
            assert_eq!(g.edge_count() * 2, count);
        }
        assert!(a.is_connected());
        // Same weights, different insertion order: bitwise the same λ₂ on both paths.
        assert_eq!(lambda2_sparse(&a).to_bits(), lambda2_sparse(&b).to_bits());
        assert_eq!(lambda2_dense(&a).to_bits(), lambda2_dense(&b).to_bits());
    }

    fn report(agent: AgentId, edges: &[(AgentId, f64)]) -> AttentionReport {
        AttentionReport {
            agent,
            tick: 0,
            // The feedback, where a test looks at it, is a tenth of the coupling.
            edges: edges
                .iter()
                .map(|&(neighbour, weight)| AttentionEdge { neighbour, weight, feedback: weight / 10.0 })
                .collect(),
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
        let g = from_reports(&index, &reports, EdgeWeight::Coupling, &mut dropped);
        assert_eq!(dropped, 3);
        assert_eq!(g.n(), 3);
        assert_eq!(g.weight(0, 2), 0.7);
        assert_eq!(g.weight(2, 0), 0.7);
        // Under the feedback weighting the same edges carry their feedback, max over directions.
        let f = from_reports(&index, &reports, EdgeWeight::Feedback, &mut 0);
        assert_eq!((f.weight(0, 2), f.weight(2, 0), f.edge_count()), (0.7 / 10.0, 0.7 / 10.0, 1));
        assert_eq!(g.weight(0, 1), 0.0);
        assert_eq!(g.weight(1, 1), 0.0);
        assert_eq!(g.weight(1, 2), 0.0);
    }

    #[test]
    fn graphs_above_the_dense_limit_store_sparse_and_keep_their_spectrum() {
        // The hypercube Q_12 (4,096 nodes, 12 edges each): λ₂ = 2 exactly.
        let d = 12;
        let n = 1 << d;
        assert!(n > DENSE_MAX_NODES);
        let mut q = Graph::new(n);
        for i in 0..n {
            for b in 0..d {
                q.set_max(i, i ^ (1 << b), 1.0);
            }
        }
        assert!(matches!(q.w, Weights::Sparse(_)));
        assert_eq!(q.edge_count(), n * d / 2);
        assert!((lambda2(&q) - 2.0).abs() < 1e-8, "λ₂(Q_12) = {}", lambda2(&q));
        // The star K_{1,n−1} with n = 3,000: λ₂ = 1.
        let mut star = Graph::new(3000);
        for j in 1..3000 {
            star.set_max(0, j, 1.0);
        }
        assert!((lambda2(&star) - 1.0).abs() < 1e-8);
        // Degrees summed in increasing j whatever the insertion order, weights raised by max,
        // absent pairs weigh 0, and a disconnected one has λ₂ = 0 exactly.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut g = Graph::new(2500);

        for _ in 0..20_000 {
            let (i, j, w) = (rng.random_range(0..2500), rng.random_range(0..2500), rng.random_range(0.0..2.0));
            g.set_max(i, j, w);
        }
        for i in 0..2500 {
            let row: Vec<f64> = (0..2500).map(|j| g.weight(i, j)).collect();
            assert_eq!(g.degree(i).to_bits(), row.iter().sum::<f64>().to_bits());
            assert_eq!(g.weight(i, i), 0.0);
        }

        assert_eq!(lambda2(&Graph::new(2500)), 0.0);
        let mut h = g.clone();
        assert_eq!(h, g);
        h.set_max(0, 1, 5.0);
        assert_ne!(h, g);
    }

    #[test]
    fn connectivity_from_reports_agrees_with_the_graph_and_counts_the_same_drops() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let mut seen = [false; 2];
        for case in 0..300 {
            let n = rng.random_range(1..40_u32);
            let ids: Vec<AgentId> = (0..n).map(|i| i * 2).collect();
            let index = NodeIndex::new(&ids);
            let reports: Vec<AttentionReport> = (0..n)
                .map(|a| AttentionReport {
                    agent: if rng.random_bool(0.05) { 999 } else { a * 2 },
                    tick: 0,
                    edges: (0..rng.random_range(0..4))
                        .map(|_| AttentionEdge {
                            // Some outside the index (odd ids), some self-edges, some weightless.
                            neighbour: rng.random_range(0..2 * n + 2),
                            weight: [1.0, 0.5, 0.0, -1.0, f64::NAN][rng.random_range(0..5)],
                            feedback: [1.0, 0.5, 0.0, -1.0, f64::INFINITY][rng.random_range(0..5)],
                        })
                        .collect(),
                    stmd: None,
                })
                .collect();
            for w in EdgeWeight::ALL {
                let (mut d1, mut d2) = (0, 0);
                let g = from_reports(&index, &reports, w, &mut d1);
                let connected = reports_connect(&index, &reports, w, &mut d2);
                assert_eq!(connected, g.is_connected(), "case {case} {w}");
                assert_eq!(d1, d2, "case {case} {w}");
                seen[usize::from(connected)] = true;
            }
        }
        assert_eq!(seen, [true, true], "both outcomes were exercised");
    }
}
