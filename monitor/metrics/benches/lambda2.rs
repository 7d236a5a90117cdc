//! SPEC §10 "monitor": λ₂ of G and G∪ per tick for N = 50 / 500 / 1000.
//!
//! Graphs are STMR-like: at every tick each agent attends to one random other agent (weight
//! uniform in (0, 1]), made undirected by max.
//!
//! - `lambda2/G-raw/N`: one such tick as it is. A random 1-out graph is usually disconnected
//!   (about ½·ln N components), so this mostly measures the dispatcher's connectivity fast path
//!   (exact 0.0, no solve); the bench prints whether each instance is connected.
//! - `lambda2/G/N`: the same tick plus a spanning path through the agents in random order
//!   (weights in (0, 1]), so it is connected and λ₂ is really solved.
//! - `lambda2/G-union/N`: the union (element-wise max) of 200 raw ticks, a much denser
//!   connected graph (about a third of all pairs at N = 1000).
//!
//! Every case calls [`lambda2`], so the dispatcher's choice (dense below
//! [`SPARSE_THRESHOLD`], sparse from there on) is what is measured. `dense-vs-sparse/*` runs
//! both solvers on the connected G and on G∪ around the threshold, which is how it was chosen.
//! `tracker/observe/1000` is one whole [`Tracker::observe`] tick at N = 1000 (G from the
//! reports, its λ₂, the union update and λ₂(G∪)), after 200 warm-up ticks.
//!
//! Run with `cargo bench -p stmr-monitor --bench lambda2`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // bench code: a failed unwrap is a failed run

use std::hint::black_box;
use std::time::Duration;

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_metrics::graph::{SPARSE_THRESHOLD, lambda2_dense, lambda2_sparse};
use stmr_metrics::{Graph, Tracker, lambda2};
use stmr_proto::{AgentId, AttentionEdge, AttentionReport, EdgeWeight, Pose};

const UNION_TICKS: usize = 200;

fn weight(rng: &mut ChaCha8Rng) -> f64 {
    1.0 - rng.random_range(0.0..1.0f64)
}

/// One tick's directed attention edges: agent i → a random other agent.
fn tick_edges(rng: &mut ChaCha8Rng, n: usize) -> Vec<(usize, usize, f64)> {
    (0..n)
        .map(|i| {
            let mut j = rng.random_range(0..n - 1);
            if j >= i {
                j += 1;
            }
            (i, j, weight(rng))
        })
        .collect()
}

fn raw_tick(rng: &mut ChaCha8Rng, n: usize) -> Graph {
    let mut g = Graph::new(n);
    for (i, j, w) in tick_edges(rng, n) {
        g.set_max(i, j, w);
    }
    g
}

fn with_spanning_path(rng: &mut ChaCha8Rng, g: &Graph) -> Graph {
    let n = g.n();
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let mut g = g.clone();
    for k in 1..n {
        g.set_max(order[k - 1], order[k], weight(rng));
    }
    g
}

fn union(rng: &mut ChaCha8Rng, n: usize) -> Graph {
    let mut g = Graph::new(n);
    for _ in 0..UNION_TICKS {
        for (i, j, w) in tick_edges(rng, n) {
            g.set_max(i, j, w);
        }
    }
    g
}

struct Cases {
    raw: Graph,
    connected: Graph,
    union: Graph,
}

fn cases(n: usize) -> Cases {
    let mut rng = ChaCha8Rng::seed_from_u64(0x1a3b_da20 + n as u64);
    let raw = raw_tick(&mut rng, n);
    let connected = with_spanning_path(&mut rng, &raw);
    let union = union(&mut rng, n);
    assert!(connected.is_connected() && union.is_connected());
    Cases { raw, connected, union }
}

fn per_tick(c: &mut Criterion) {
    let mut group = c.benchmark_group("lambda2");
    group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    for n in [50usize, 500, 1000] {
        let cs = cases(n);
        eprintln!(
            "N = {n}: G-raw {} edges ({}), G {} edges, G-union {} edges",
            cs.raw.edge_count(),
            if cs.raw.is_connected() { "connected" } else { "disconnected" },
            cs.connected.edge_count(),
            cs.union.edge_count()
        );
        for (name, g) in [("G-raw", &cs.raw), ("G", &cs.connected), ("G-union", &cs.union)] {
            group.bench_with_input(BenchmarkId::new(name, n), g, |b, g| b.iter(|| lambda2(black_box(g))));
        }
    }
    group.finish();
}

fn dense_vs_sparse(c: &mut Criterion) {
    let mut group = c.benchmark_group("dense-vs-sparse");
    group.sample_size(10).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(2));
    for n in [100usize, 150, SPARSE_THRESHOLD, 300, 500] {
        let cs = cases(n);
        for (name, g) in [("G", &cs.connected), ("G-union", &cs.union)] {
            let (d, s) = (lambda2_dense(g), lambda2_sparse(g));
            assert!((d - s).abs() <= 1e-8, "{name} {n}: dense {d} sparse {s}");
            group.bench_with_input(BenchmarkId::new(format!("{name}/dense"), n), g, |b, g| {
                b.iter(|| lambda2_dense(black_box(g)));
            });
            group.bench_with_input(BenchmarkId::new(format!("{name}/sparse"), n), g, |b, g| {
                b.iter(|| lambda2_sparse(black_box(g)));
            });
        }
    }
    group.finish();
}

fn reports(rng: &mut ChaCha8Rng, n: usize, tick: u64) -> Vec<AttentionReport> {
    tick_edges(rng, n)
        .into_iter()
        .map(|(i, j, weight)| AttentionReport {
            agent: i as AgentId,
            tick,
            edges: vec![AttentionEdge { neighbour: j as AgentId, weight, feedback: weight }],
            stmd: None,
        })
        .collect()
}

fn tracker_observe(c: &mut Criterion) {
    const N: usize = 1000;
    let mut rng = ChaCha8Rng::seed_from_u64(0x7ac4);
    let ids: Vec<AgentId> = (0..N as AgentId).collect();
    let poses: Vec<Pose> = ids
        .iter()
        .map(|&agent| Pose {
            agent,
            tick: 0,
            stamp: 0.0,
            x: 0.0,
            y: 0.0,
            theta: rng.random_range(-3.0..3.0),
            v: 0.1,
            omega: 0.0,
        })
        .collect();
    let mut tracker = Tracker::new(&ids, EdgeWeight::Coupling);
    let mut tick = 0u64;
    for _ in 0..UNION_TICKS {
        let r = reports(&mut rng, N, tick);
        tracker.observe(tick, tick as f64 * 0.05, &poses, &r);
        tick += 1;
    }
    // Fresh reports every tick (made outside the timed part), so G∪ keeps changing and its λ₂
    // is recomputed nearly every tick, as in a live run.
    let mut next = tick;
    let mut group = c.benchmark_group("tracker");
    group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    group.bench_function(BenchmarkId::new("observe", N), |b| {
        b.iter_batched(
            || {
                next += 1;
                (next, reports(&mut rng, N, next))
            },
            |(tick, r)| black_box(tracker.observe(tick, tick as f64 * 0.05, &poses, &r)),
            BatchSize::SmallInput,
        );
    });
    group.finish();
}

criterion_group!(benches, per_tick, dense_vs_sparse, tracker_observe);
criterion_main!(benches);
