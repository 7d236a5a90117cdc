//! Sparse λ₂: Lanczos with full reorthogonalisation on 1⊥ (the Laplacian's kernel deflated),
//! over the nonzero weights only.
//!
//! Two operators, both symmetric on 1⊥, whose *largest* eigenvalue gives λ₂:
//!
//! - **shift-invert** (graphs sparse enough that a Cholesky factor of the grounded Laplacian is
//!   cheap): L⁺ applied as "solve L₀ z = b" with L₀ = L minus the row and column of one node
//!   (positive definite for a connected graph; faer's sparse Cholesky with AMD ordering), then
//!   projected on 1⊥. Its eigenvalues are 1/λ_i, so the top one, 1/λ₂, is well separated even
//!   when λ₂ is tiny and crowded (path-like graphs, spatial swarms): a few dozen steps.
//! - **shifted** (denser graphs, or when the factor would fill in): M = c·I − L with
//!   c = 2·max weighted degree + 1. The spectrum of L lies in [0, 2·max degree] (Gershgorin), so
//!   M is positive with the order of L reversed and its top eigenvalue on 1⊥ is c − λ₂.
//!
//! Every answer is checked on L itself: the Ritz vector y (unit, ⟂ 1) gives ρ = yᵀLy and
//! r = ‖Ly − ρy‖, and ρ is returned only if r ≤ [`accept_residual`] (1e-9 while c ≤ 10⁴, i.e.
//! max weighted degree ≤ 5000; 1e-13·c beyond). A symmetric matrix has an eigenvalue within r
//! of ρ; that it is λ₂ (and not a higher one) rests, as for any Krylov method, on the Ritz value
//! having converged to the operator's top eigenvalue from a random start. Anything else (no
//! convergence within the step budget, a failed factorisation, a failed check, non-finite
//! numbers) is `None`, and the caller uses the dense solver. Nothing here panics.
//!
//! faer's own Krylov–Schur solver (`matrix_free::eigen::partial_self_adjoint_eigen`) was
//! measured first and not kept: it panics for n ≤ its subspace size (64), its reorthogonalisation
//! loop recomputes an overflow-safe ‖v‖ for every basis vector (≈ 60 % of its time), and on
//! M it needed ~860 operator applications (0.4 s) for a connected STMR-like graph at N = 1000.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{CholeskySymbolicParams, SymmetricOrdering, factorize_symbolic_cholesky};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, MatMut, Par, Side};

use super::Graph;

/// The sparse solver is only attempted from this many nodes on (below it the dense solver is
/// cheaper anyway).
pub const MIN_NODES: usize = 65;

/// Shift-invert is tried first when W has at most this many nonzeros per row on average, and
/// only after the shifted operator has failed otherwise (the ordering costs O(nnz), denser
/// graphs fill the factor in, and their λ₂ is usually well separated anyway).
const SHIFT_INVERT_MAX_AVG_DEGREE: usize = 32;
/// Shift-invert is given up when the Cholesky factor would hold more than this many nonzeros
/// per row on average (a dense triangle has n/2).
const SHIFT_INVERT_MAX_FACTOR_PER_ROW: usize = 256;
/// Lanczos steps per run, and runs (each restarted from the previous Ritz vector).
const SHIFT_INVERT_STEPS: usize = 120;
const SHIFTED_STEPS: usize = 250;
const RUNS: usize = 2;

/// Ritz residual at which a Ritz vector is checked on L (in units of L).
fn stop_residual(c: f64) -> f64 {
    1e-10_f64.max(1e-14 * c)
}

/// True residual ‖Ly − ρy‖ accepted.
fn accept_residual(c: f64) -> f64 {
    10.0 * stop_residual(c)
}

/// Compressed sparse rows of the weights (nonzero entries only) plus the weighted degrees.
#[derive(Debug, Clone)]
struct Csr {
    start: Vec<usize>,
    col: Vec<u32>,
    val: Vec<f64>,
    degree: Vec<f64>,
}

impl Csr {
    fn from_graph(g: &Graph) -> Option<Self> {
        let n = g.n();
        let mut start = Vec::with_capacity(n + 1);
        let mut col = Vec::new();
        let mut val = Vec::new();
        let mut degree = Vec::with_capacity(n);
        start.push(0);
        let n32 = u32::try_from(n).ok()?;
        let mut nbrs: Vec<usize> = Vec::new();
        for i in 0..n {
            // In increasing j, so that the degree sums run in the dense row order (bitwise the
            // same as `Graph::degree`) whatever order the edges were added in: dense rows are
            // scanned (branch-free compaction), sparse ones sorted.
            let mut d = 0.0;
            if let Some(row) = g.dense_row(i).filter(|_| g.neighbours(i).len() * 16 >= n) {
                let base = col.len();
                col.resize(base + n, 0);
                val.resize(base + n, 0.0);
                let mut k = base;
                for (j, &w) in (0..n32).zip(row) {
                    col[k] = j;
                    val[k] = w;
                    k += usize::from(w > 0.0);
                }
                col.truncate(k);
                val.truncate(k);
                d = val[base..].iter().sum();
            } else {
                nbrs.clear();
                nbrs.extend_from_slice(g.neighbours(i));
                nbrs.sort_unstable();
                for &j in &nbrs {
                    let w = g.weight(i, j);
                    col.push(u32::try_from(j).ok()?);
                    val.push(w);
                    d += w;
                }
            }
            degree.push(d);
            start.push(col.len());
        }
        Some(Self { start, col, val, degree })
    }

    fn n(&self) -> usize {
        self.degree.len()
    }

    /// (W·x)_i (four partial sums, so that the gathers overlap).
    fn wx(&self, i: usize, x: &[f64]) -> f64 {
        let (a, b) = (self.start[i], self.start[i + 1]);
        let (col, val) = (&self.col[a..b], &self.val[a..b]);
        let mut acc = [0.0; 4];
        let mut cc = col.chunks_exact(4);
        let mut vc = val.chunks_exact(4);
        for (c, v) in (&mut cc).zip(&mut vc) {
            for l in 0..4 {
                acc[l] += v[l] * x[c[l] as usize];
            }
        }
        let tail: f64 = cc.remainder().iter().zip(vc.remainder()).map(|(&j, &w)| w * x[j as usize]).sum();
        (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
    }

    /// y = L·x.
    fn laplacian_mul(&self, x: &[f64], y: &mut [f64]) {
        for (i, (yi, (&d, &xi))) in y.iter_mut().zip(self.degree.iter().zip(x)).enumerate() {
            *yi = d * xi - self.wx(i, x);
        }
    }

    /// y = (c·I − L)·x.
    fn shifted_mul(&self, c: f64, x: &[f64], y: &mut [f64]) {
        for (i, (yi, (&d, &xi))) in y.iter_mut().zip(self.degree.iter().zip(x)).enumerate() {
            *yi = (c - d) * xi + self.wx(i, x);
        }
    }
}

/// aᵀb with eight partial sums (vectorisable; a single running sum is latency-bound).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let mut ac = a.chunks_exact(8);
    let mut bc = b.chunks_exact(8);
    for (x, y) in (&mut ac).zip(&mut bc) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f64 = ac.remainder().iter().zip(bc.remainder()).map(|(x, y)| x * y).sum();
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// Removes the component along 1.
fn project(x: &mut [f64]) {
    let mut acc = [0.0; 8];
    let mut chunks = x.chunks_exact(8);
    for c in &mut chunks {
        for l in 0..8 {
            acc[l] += c[l];
        }
    }
    let total = acc.iter().sum::<f64>() + chunks.remainder().iter().sum::<f64>();
    #[allow(clippy::cast_precision_loss)]
    let mean = total / x.len() as f64;
    for v in x {
        *v -= mean;
    }
}

/// Normalises x in place; false (x unchanged) when its norm is 0 or not finite.
fn normalise(x: &mut [f64]) -> bool {
    let norm = dot(x, x).sqrt();
    let ok = norm > 0.0 && norm.is_finite();
    if ok {
        for v in x.iter_mut() {
            *v /= norm;
        }
    }
    ok
}

/// Deterministic pseudo-random start vector in [−1, 1)ⁿ (splitmix64).
fn start_vector(n: usize) -> Vec<f64> {
    let mut state: u64 = 0x5354_4d52_2024_0001;
    (0..n)
        .map(|_| {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            #[allow(clippy::cast_precision_loss)] // 53 random bits
            let u = (z >> 11) as f64 / (1u64 << 53) as f64;
            2.0 * u - 1.0
        })
        .collect()
}

/// Largest eigenvalue of the symmetric tridiagonal matrix with diagonal `a` and off-diagonal
/// `b` (`b.len() + 1 == a.len()`), and its unit eigenvector: Sturm-sequence bisection, then
/// inverse iteration with a pivoted tridiagonal solve.
fn tridiagonal_top(a: &[f64], b: &[f64]) -> Option<(f64, Vec<f64>)> {
    let k = a.len();
    if k == 0 || b.len() + 1 != k {
        return None;
    }
    if k == 1 {
        return Some((a[0], vec![1.0]));
    }
    let off = |i: usize| -> f64 {
        let l = if i > 0 { b[i - 1].abs() } else { 0.0 };
        let r = if i + 1 < k { b[i].abs() } else { 0.0 };
        l + r
    };
    let mut lo = (0..k).map(|i| a[i] - off(i)).fold(f64::INFINITY, f64::min);
    let mut hi = (0..k).map(|i| a[i] + off(i)).fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let scale = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
    let pivmin = f64::MIN_POSITIVE.max(f64::EPSILON * f64::EPSILON * scale * scale);
    // Number of eigenvalues < x.
    let below = |x: f64| -> usize {
        let mut count = 0;
        let mut d = a[0] - x;
        for i in 0..k {
            if i > 0 {
                d = a[i] - x - b[i - 1] * b[i - 1] / d;
            }
            if d.abs() < pivmin {
                d = -pivmin;
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    };
    // Invariant: below(lo) ≤ k − 1 < k = below(hi) (up to the Gershgorin slack).
    lo -= f64::EPSILON * scale;
    hi += f64::EPSILON * scale;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi || hi - lo <= 2.0 * f64::EPSILON * scale {
            break;
        }
        if below(mid) == k {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let theta = 0.5 * (lo + hi);
    // Inverse iteration on T − θ·I.
    let tiny = f64::EPSILON * scale;
    let diag: Vec<f64> = a.iter().map(|&ai| ai - theta).collect();
    let mut s = vec![1.0; k];
    for _ in 0..3 {
        solve_tridiagonal(b, &diag, b, &mut s, tiny);
        if !normalise(&mut s) || !s.iter().all(|v| v.is_finite()) {
            return None;
        }
    }
    Some((theta, s))
}

/// Solves the tridiagonal system (sub `dl`, diagonal `d`, super `du`) · x = rhs in place by
/// Gaussian elimination with partial pivoting (LAPACK `dgtsv`); zero pivots are replaced by
/// `tiny` (this is for inverse iteration, where near-singularity is the point).
fn solve_tridiagonal(dl: &[f64], d: &[f64], du: &[f64], rhs: &mut [f64], tiny: f64) {
    let n = d.len();
    let mut d = d.to_vec();
    let mut dl = dl.to_vec();
    let mut du = du.to_vec();
    let mut du2 = vec![0.0; n];
    for i in 0..n.saturating_sub(1) {
        if d[i].abs() >= dl[i].abs() {
            if d[i] != 0.0 {
                let m = dl[i] / d[i];
                d[i + 1] -= m * du[i];
                rhs[i + 1] -= m * rhs[i];
            }
            dl[i] = 0.0;
        } else {
            let m = d[i] / dl[i];
            d[i] = dl[i];
            let t = d[i + 1];
            d[i + 1] = du[i] - m * t;
            if i + 2 < n {
                du2[i] = du[i + 1];
                du[i + 1] = -m * du2[i];
            }
            du[i] = t;
            let t = rhs[i];
            rhs[i] = rhs[i + 1];
            rhs[i + 1] = t - m * rhs[i];
        }
    }
    for v in &mut d {
        if v.abs() < tiny {
            *v = if *v < 0.0 { -tiny } else { tiny };
        }
    }
    for i in (0..n).rev() {
        let mut r = rhs[i];
        if i + 1 < n {
            r -= du[i] * rhs[i + 1];
        }
        if i + 2 < n {
            r -= du2[i] * rhs[i + 2];
        }
        rhs[i] = r / d[i];
    }
}

/// Lanczos with full reorthogonalisation (two modified Gram–Schmidt passes, against 1 and
/// every basis vector) for the largest eigenvalue of `op` on 1⊥, restarted `RUNS` times from
/// the latest Ritz vector. `ritz_residual(θ, estimate)` converts the Lanczos residual
/// estimate of `op` into one for L; `accept(y)` checks a unit Ritz vector y ⟂ 1 on L and
/// returns λ₂ when it passes.
fn lanczos_top(
    n: usize,
    steps: usize,
    op: &mut dyn FnMut(&[f64], &mut [f64]) -> bool,
    ritz_residual: &dyn Fn(f64, f64) -> f64,
    stop: f64,
    accept: &mut dyn FnMut(&[f64]) -> Option<f64>,
) -> Option<f64> {
    let steps = steps.min(n.saturating_sub(1)).max(1);
    let mut v = start_vector(n);
    for _ in 0..RUNS {
        project(&mut v);
        if !normalise(&mut v) {
            return None;
        }
        let mut basis: Vec<Vec<f64>> = vec![v];
        let mut alpha: Vec<f64> = Vec::with_capacity(steps);
        let mut beta: Vec<f64> = Vec::with_capacity(steps);
        let mut w = vec![0.0; n];
        let mut last_ritz: Option<Vec<f64>> = None;
        for j in 0..steps {
            if !op(&basis[j], &mut w) {
                return None;
            }
            let a = dot(&basis[j], &w);
            axpy(-a, &basis[j], &mut w);
            if j > 0 {
                axpy(-beta[j - 1], &basis[j - 1], &mut w);
            }
            let mut a = a;
            for _ in 0..2 {
                project(&mut w);
                for (i, q) in basis.iter().enumerate() {
                    let h = dot(q, &w);
                    axpy(-h, q, &mut w);
                    if i == j {
                        a += h;
                    }
                }
            }
            alpha.push(a);
            let b = dot(&w, &w).sqrt();
            if !(a.is_finite() && b.is_finite()) {
                return None;
            }
            let (theta, s) = tridiagonal_top(&alpha, &beta)?;
            let invariant = b <= f64::EPSILON * theta.abs().max(f64::MIN_POSITIVE) * 16.0;
            let estimate = b * s[j].abs();
            if invariant || ritz_residual(theta, estimate) <= stop || j + 1 == steps {
                let mut y = vec![0.0; n];
                for (q, &si) in basis.iter().zip(&s) {
                    axpy(si, q, &mut y);
                }
                project(&mut y);
                if !normalise(&mut y) {
                    return None;
                }
                if let Some(l2) = accept(&y) {
                    return Some(l2);
                }
                last_ritz = Some(y);
                if invariant || j + 1 == steps {
                    break;
                }
            }
            beta.push(b);
            for x in &mut w {
                *x /= b;
            }
            basis.push(std::mem::replace(&mut w, vec![0.0; n]));
        }
        // Restart from the best Ritz vector so far, nudged so that it is not an exact
        // (failed) invariant subspace again.
        let mut next = last_ritz?;
        let noise = start_vector(n);
        axpy(1e-3, &noise, &mut next);
        v = next;
    }
    None
}

/// Checks a unit vector y ⟂ 1 on L: ρ = yᵀLy if ‖Ly − ρy‖ ≤ `tol`.
fn check_on_laplacian(csr: &Csr, y: &[f64], tol: f64) -> Option<f64> {
    let mut ly = vec![0.0; y.len()];
    csr.laplacian_mul(y, &mut ly);
    let rho = dot(y, &ly);
    let r2: f64 = ly.iter().zip(y).map(|(l, v)| (l - rho * v) * (l - rho * v)).sum();
    (rho.is_finite() && r2.sqrt() <= tol).then_some(rho.max(0.0))
}

/// Cholesky factor of the grounded Laplacian L₀ (node `ground` removed), if it is cheap.
struct Grounded {
    ground: usize,
    symbolic: faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
    values: Vec<f64>,
    buffer: MemBuffer,
}

impl Grounded {
    fn new(csr: &Csr) -> Option<Self> {
        let n = csr.n();
        let m = n.checked_sub(1)?;
        // Ground the node of largest degree (the best-conditioned choice).
        let ground = (0..n).max_by(|&i, &j| csr.degree[i].total_cmp(&csr.degree[j]))?;
        let idx = |i: usize| if i < ground { i } else { i - 1 };
        let mut triplets = Vec::with_capacity(csr.col.len() / 2 + m);
        for i in (0..n).filter(|&i| i != ground) {
            triplets.push(Triplet { row: idx(i), col: idx(i), val: csr.degree[i] });
            for k in csr.start[i]..csr.start[i + 1] {
                let j = csr.col[k] as usize;
                if j < i && j != ground {
                    triplets.push(Triplet { row: idx(i), col: idx(j), val: -csr.val[k] });
                }
            }
        }
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(m, m, &triplets).ok()?;
        let symbolic = factorize_symbolic_cholesky(
            a.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .ok()?;
        if symbolic.len_val() > SHIFT_INVERT_MAX_FACTOR_PER_ROW * n {
            return None;
        }
        let par = Par::Seq;
        let mut values = Vec::new();
        values.try_reserve_exact(symbolic.len_val()).ok()?;
        values.resize(symbolic.len_val(), 0.0);
        let mut buffer = MemBuffer::try_new(StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, par),
        ]))
        .ok()?;
        symbolic
            .factorize_numeric_llt(
                &mut values,
                a.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                par,
                MemStack::new(&mut buffer),
                Default::default(),
            )
            .ok()?;
        Some(Self { ground, symbolic, values, buffer })
    }

    /// y = L⁺·x for x ⟂ 1 (then projected on 1⊥): solve L₀ z = x without the ground entry.
    fn apply(&mut self, x: &[f64], y: &mut [f64], rhs: &mut Vec<f64>) -> bool {
        let g = self.ground;
        rhs.clear();
        rhs.extend(x.iter().enumerate().filter(|&(i, _)| i != g).map(|(_, &v)| v));
        let m = rhs.len();
        let llt = faer::sparse::linalg::cholesky::LltRef::<'_, usize, f64>::new(&self.symbolic, &self.values);
        let mat = MatMut::from_column_major_slice_mut(rhs.as_mut_slice(), m, 1);
        llt.solve_in_place_with_conj(Conj::No, mat, Par::Seq, MemStack::new(&mut self.buffer));
        let mut k = 0;
        for (i, yi) in y.iter_mut().enumerate() {
            if i == g {
                *yi = 0.0;
            } else {
                *yi = rhs[k];
                k += 1;
            }
        }
        project(y);
        y.iter().all(|v| v.is_finite())
    }
}

/// Which operator(s) [`lambda2_with`] may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Strategy {
    /// Shift-invert first when W has at most [`SHIFT_INVERT_MAX_AVG_DEGREE`] nonzeros per row,
    /// else the shifted operator first; the other one if the first fails.
    Auto,
    /// Shift-invert only.
    #[cfg(test)]
    ShiftInvert,
    /// The shifted operator only.
    #[cfg(test)]
    Shifted,
}

/// λ₂ of a connected graph with n ≥ [`MIN_NODES`], or `None` (too small, not finite, no
/// convergence, failed check): the caller then solves densely.
pub(crate) fn lambda2(g: &Graph) -> Option<f64> {
    lambda2_with(g, Strategy::Auto)
}

pub(crate) fn lambda2_with(g: &Graph, strategy: Strategy) -> Option<f64> {
    let n = g.n();
    if n < MIN_NODES {
        return None;
    }
    let csr = Csr::from_graph(g)?;
    let max_degree = csr.degree.iter().copied().fold(0.0, f64::max);
    let c = 2.0 * max_degree + 1.0;
    if !c.is_finite() {
        return None;
    }
    let (stop, tol) = (stop_residual(c), accept_residual(c));
    let mut accept = |y: &[f64]| check_on_laplacian(&csr, y, tol);

    let shift_invert = |accept: &mut dyn FnMut(&[f64]) -> Option<f64>| {
        let mut grounded = Grounded::new(&csr)?;
        let mut rhs = Vec::with_capacity(n);
        let mut op = |x: &[f64], y: &mut [f64]| grounded.apply(x, y, &mut rhs);
        // A·y = θ·y + f with A ≈ L⁺ gives L·y − y/θ ≈ −L·f/θ, so ‖r_L‖ ≲ c·‖f‖/θ.
        let ritz = |theta: f64, est: f64| if theta > 0.0 { c * est / theta } else { f64::INFINITY };
        lanczos_top(n, SHIFT_INVERT_STEPS, &mut op, &ritz, stop, accept)
    };
    let shifted = |accept: &mut dyn FnMut(&[f64]) -> Option<f64>| {
        let mut op = |x: &[f64], y: &mut [f64]| {
            csr.shifted_mul(c, x, y);
            true
        };
        // M·y − θ·y = −(L·y − (c − θ)·y): the same residual.
        let ritz = |_theta: f64, est: f64| est;
        lanczos_top(n, SHIFTED_STEPS, &mut op, &ritz, stop, accept)
    };
    match strategy {
        Strategy::Auto if csr.col.len() <= SHIFT_INVERT_MAX_AVG_DEGREE * n => {
            shift_invert(&mut accept).or_else(|| shifted(&mut accept))
        }
        Strategy::Auto => shifted(&mut accept).or_else(|| shift_invert(&mut accept)),
        #[cfg(test)]
        Strategy::ShiftInvert => shift_invert(&mut accept),
        #[cfg(test)]
        Strategy::Shifted => shifted(&mut accept),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tridiagonal_top_matches_dense() {
        let a = [2.0, -1.0, 0.5, 3.0, 3.0, 1.0];
        let b = [1.0, 0.3, 2.0, 1e-9, 0.7];
        let (theta, s) = tridiagonal_top(&a, &b).unwrap_or_else(|| panic!("no top"));
        let k = a.len();
        let t = nalgebra::DMatrix::from_fn(k, k, |i, j| {
            if i == j {
                a[i]
            } else if i == j + 1 {
                b[j]
            } else if j == i + 1 {
                b[i]
            } else {
                0.0
            }
        });
        let top = t.symmetric_eigenvalues().iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!((theta - top).abs() < 1e-13, "{theta} vs {top}");
        let ts = &t * nalgebra::DVector::from_column_slice(&s);
        for i in 0..k {
            assert!((ts[i] - theta * s[i]).abs() < 1e-12);
        }
        // Pivoting case: zero leading diagonal.
        let (theta, _) = tridiagonal_top(&[0.0, 0.0], &[1.0]).unwrap_or_else(|| panic!("no top"));
        assert!((theta - 1.0).abs() < 1e-15);
    }
}
