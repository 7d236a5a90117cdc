//! Agent-steps per second: one agent-step is one [`Agent::decide`] call (render + STMD +
//! control) for one agent. Each case builds N agents and one random frame and measures a round
//! in which every agent decides once on that frame; `Throughput::Elements(N)` makes criterion
//! report agent-steps/s.
//!
//! Run with `cargo bench -p stmr-agent --bench agent_step`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_agent::Agent;
use stmr_config::Scenario;
use stmr_proto::{AgentId, Pose, PoseFrame};

const DT: f64 = 0.05;
const SPEED: f64 = 0.1;

fn scenario(model: &str, n: u32) -> Scenario {
    let text = format!(
        "name = \"bench\"\nagents = {n}\ndt = {DT}\nduration = 1.0\nspeed = {SPEED}\n\
         [render]\nmodel = \"{model}\"\npixels = 360\nradius = 0.1\n"
    );
    Scenario::from_toml_str(&text, "agent_step bench").unwrap_or_else(|e| panic!("bench scenario is invalid: {e}"))
}

/// Positions uniform in a square of side √N·0.7 m (the paper's density: 20 agents in ~3 m),
/// headings uniform, v = 0.1, ω uniform in ±0.3.
fn random_frame(n: u32, seed: u64) -> PoseFrame {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let half = f64::from(n).sqrt() * 0.7 / 2.0;
    let poses = (0..n)
        .map(|agent: AgentId| Pose {
            agent,
            tick: 0,
            stamp: 0.0,
            x: rng.random_range(-half..half),
            y: rng.random_range(-half..half),
            theta: rng.random_range(-PI..PI),
            v: SPEED,
            omega: rng.random_range(-0.3..0.3),
        })
        .collect();
    PoseFrame { tick: 0, stamp: 0.0, poses }
}

fn agent_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("agent_step");
    group.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    for model in ["point", "disc"] {
        for n in [20_u32, 50, 200] {
            let scenario = scenario(model, n);
            let mut agents: Vec<Agent> = (0..n).map(|id| Agent::new(id, &scenario)).collect();
            let mut frame = random_frame(n, 0x5747_4d52 + u64::from(n));
            let mut tick = 0_u64;
            group.throughput(Throughput::Elements(u64::from(n)));
            group.bench_function(BenchmarkId::new(model, n), |b| {
                b.iter(|| {
                    // Every round needs a newer tick, or `decide` reports a stale frame.
                    tick += 1;
                    frame.tick = tick;
                    #[allow(clippy::cast_precision_loss)]
                    let stamp = tick as f64 * DT;
                    frame.stamp = stamp;
                    for agent in &mut agents {
                        let decision = agent.decide(black_box(&frame)).unwrap_or_else(|e| panic!("decide failed: {e}"));
                        black_box(decision);
                    }
                });
            });
        }
    }
    group.finish();
}

/// The camera pipeline (`render.flow = "image"`) per agent-step at the robots' settings (640
/// pixels, 4 rays a pixel, blur and noise, Farnebäck 3 levels / window 15, a frame every tick)
/// and at 1440 pixels; then its two stages alone at 640 pixels: the line render of 19
/// neighbours, and each image method on a pair of lines.
fn camera(c: &mut Criterion) {
    let mut group = c.benchmark_group("camera");
    group.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    let n = 20;
    for (algorithm, pixels) in [("farneback", 640), ("lucas-kanade", 640), ("farneback", 1440)] {
        let text = format!(
            "name = \"bench\"\nagents = {n}\ndt = {DT}\nduration = 1.0\nspeed = {SPEED}\n[controller]\nkind = \"stmr-pursuit\"\n\
             [render]\nmodel = \"disc\"\nradius = 0.1\nflow = \"image\"\n[camera]\npixels = {pixels}\nalgorithm = \"{algorithm}\"\n"
        );
        let scenario = Scenario::from_toml_str(&text, "camera bench").unwrap();
        let mut agents: Vec<Agent> = (0..n).map(|id| Agent::new(id, &scenario)).collect();
        let mut frame = random_frame(n, 0x4341_4d45);
        let mut tick = 0_u64;
        group.throughput(Throughput::Elements(u64::from(n)));
        group.bench_function(BenchmarkId::new(format!("agent_step/{algorithm}"), pixels), |b| {
            b.iter(|| {
                tick += 1;
                frame.tick = tick;
                for agent in &mut agents {
                    black_box(agent.decide(black_box(&frame)).unwrap());
                }
            });
        });
    }
    let scenario = Scenario::from_toml_str(
        &format!("name = \"bench\"\nagents = {n}\n[render]\nflow = \"image\"\n"),
        "camera bench",
    )
    .unwrap();
    let eye = stmr_agent::perception::camera::Eye::new(0, &scenario).unwrap();
    let camera = eye.camera().clone();
    let frame = random_frame(n, 0x4341_4d45);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let look = |_| stmr_agent::perception::camera::Look { level: 0.3, stripes: 0.1, cycles: 6.0 };
    group.throughput(Throughput::Elements(1));
    group.bench_function("render/640", |b| {
        b.iter(|| black_box(camera.render(&frame.poses[0], black_box(&frame.poses), look, &mut rng)));
    });
    let a = camera.render(&frame.poses[0], &frame.poses, look, &mut rng);
    let b2 = camera.render(&frame.poses[0], &frame.poses, look, &mut rng);
    use stmr_agent::perception::camera::{LkParams, lucas_kanade};
    use stmr_agent::perception::farneback::{FarnebackParams, farneback};
    group.bench_function("farneback/640", |b| {
        b.iter(|| black_box(farneback(black_box(&a), &b2, FarnebackParams::default())));
    });
    group.bench_function("lucas-kanade/640", |b| {
        b.iter(|| {
            black_box(lucas_kanade(black_box(&a), &b2, LkParams { window: 3.75, levels: 4, ..LkParams::default() }))
        });
    });
    group.finish();
}

/// The state snapshot an agent process takes before each decision (so that a second, different
/// frame for one tick is decided on from the same state): one `Agent::clone` per agent-step, for
/// a disc agent of 20 and a camera agent at the robots' 640 pixels, each after a few decisions.
fn snapshot(c: &mut Criterion) {
    let mut group = c.benchmark_group("snapshot");
    group.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    let n = 20;
    let camera = format!(
        "name = \"bench\"\nagents = {n}\ndt = {DT}\nduration = 1.0\nspeed = {SPEED}\n[controller]\nkind = \"stmr-pursuit\"\n\
         [render]\nmodel = \"disc\"\nradius = 0.1\nflow = \"image\"\n[camera]\npixels = 640\n"
    );
    for (name, scenario) in
        [("disc", scenario("disc", n)), ("camera", Scenario::from_toml_str(&camera, "bench").unwrap())]
    {
        let mut agent = Agent::new(0, &scenario);
        let mut frame = random_frame(n, 0x534e_4150);
        for tick in 1..5 {
            frame.tick = tick;
            agent.decide(&frame).unwrap();
        }
        group.throughput(Throughput::Elements(1));
        group.bench_function(BenchmarkId::new("clone", name), |b| b.iter(|| black_box(black_box(&agent).clone())));
    }
    group.finish();
}

criterion_group!(benches, agent_step, camera, snapshot);
criterion_main!(benches);
