//! The comparison models from first principles: Vicsek reaches the circular mean, Cucker–Smale
//! conserves the mean velocity, MA-WFI turns a heading offset inside a formation back to zero,
//! motion camouflage keeps the line of sight fixed, and a non-reactive agent keeps its velocity.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::f64::consts::{PI, TAU};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_agent::Agent;
use stmr_config::Scenario;
use stmr_proto::{Pose, PoseFrame, wrap_angle};
use stmr_world::World;

fn scenario(n: u32, extra: &str) -> Scenario {
    let text = format!("name = \"m\"\nagents = {n}\ndt = 0.05\nduration = 60.0\nspeed = 0.1\n{extra}");
    Scenario::from_toml_str(&text, "models.toml").unwrap()
}

fn explicit(poses: &[(f64, f64, f64)]) -> String {
    let list: Vec<String> =
        poses.iter().map(|(x, y, t)| format!("{{ x = {x:?}, y = {y:?}, theta = {t:?} }}")).collect();
    format!("[initial]\nkind = \"poses\"\nposes = [{}]\n", list.join(", "))
}

/// Run `ticks` steps of world + agents; returns the frames 0..=ticks.
fn run(s: &Scenario, ticks: u64) -> Vec<PoseFrame> {
    let mut world = World::new(s, s.seed);
    let mut agents: Vec<Agent> = (0..s.agents).map(|i| Agent::new(i, s)).collect();
    let mut frames = vec![world.frame().clone()];
    for _ in 0..ticks {
        let cmds: Vec<_> = agents.iter_mut().map(|a| a.decide(world.frame()).unwrap().command).collect();
        world.step(|id| cmds.get(id as usize).copied());
        frames.push(world.frame().clone());
    }
    frames
}

fn circular_mean(h: impl Iterator<Item = f64> + Clone) -> f64 {
    h.clone().map(f64::sin).sum::<f64>().atan2(h.map(f64::cos).sum::<f64>())
}

#[test]
fn vicsek_without_noise_and_everyone_in_range_reaches_the_circular_mean() {
    // K_v = 1/dt and no saturation: one step turns every agent exactly onto θ̄ (the discrete
    // Vicsek update θᵢ ← θ̄).
    let s =
        scenario(12, "[controller]\nkind = \"vicsek\"\ngain = 20.0\nradius = 100.0\n[limits]\nomega_max = 1000.0\n");
    let frames = run(&s, 3);
    let mean = circular_mean(frames[0].poses.iter().map(|p| p.theta));
    for p in &frames[1].poses {
        assert!(wrap_angle(p.theta - mean).abs() < 1e-12, "{} vs {mean}", p.theta);
    }
    // …and stays there.
    for p in &frames[3].poses {
        assert!(wrap_angle(p.theta - mean).abs() < 1e-12);
    }
    // With an ordinary gain it converges to the same heading.
    let s = scenario(12, "[controller]\nkind = \"vicsek\"\ngain = 1.0\nradius = 100.0\n");
    let frames = run(&s, 400);
    let spread =
        frames[400].poses.iter().map(|p| wrap_angle(p.theta - frames[400].poses[0].theta).abs()).fold(0.0, f64::max);
    assert!(spread < 1e-3, "{spread}");
}

#[test]
fn vicsek_noise_is_seeded_and_attention_follows_the_radius() {
    let s = scenario(8, "[controller]\nkind = \"vicsek\"\nnoise = 0.5\nradius = 1.0\n");
    assert_eq!(run(&s, 50), run(&s, 50));
    let frame = World::new(&s, s.seed).frame().clone();
    let mut a = Agent::new(0, &s);
    let d = a.decide(&frame).unwrap();
    let me = &frame.poses[0];
    let mut expected: Vec<u32> =
        frame.poses[1..].iter().filter(|p| (p.x - me.x).hypot(p.y - me.y) <= 1.0).map(|p| p.agent).collect();
    expected.sort_unstable();
    let got: Vec<u32> = d.attention.edges.iter().map(|e| e.neighbour).collect();
    assert_eq!(got, expected);
    assert!(d.attention.stmd.is_none());
}

fn mean_velocity(f: &PoseFrame) -> (f64, f64) {
    let n = f.poses.len() as f64;
    (
        f.poses.iter().map(|p| p.v * p.theta.cos()).sum::<f64>() / n,
        f.poses.iter().map(|p| p.v * p.theta.sin()).sum::<f64>() / n,
    )
}

#[test]
fn cucker_smale_conserves_the_mean_velocity_when_nothing_saturates() {
    let s = scenario(
        15,
        "[controller]\nkind = \"cucker-smale\"\ngain = 1.0\nsigma = 1.0\nbeta = 0.25\ncoupling = 0.5\n[limits]\nomega_max = 1000.0\n",
    );
    let frames = run(&s, 300);
    let m0 = mean_velocity(&frames[0]);
    for f in &frames[1..] {
        let m = mean_velocity(f);
        assert!((m.0 - m0.0).abs() < 1e-12 && (m.1 - m0.1).abs() < 1e-12, "tick {}: {m:?} vs {m0:?}", f.tick);
        assert!(f.poses.iter().all(|p| p.v <= 0.22), "saturation would break conservation");
    }
    // And the velocities align: the spread around the mean shrinks.
    let spread = |f: &PoseFrame| {
        let m = mean_velocity(f);
        f.poses.iter().map(|p| (p.v * p.theta.cos() - m.0).hypot(p.v * p.theta.sin() - m.1)).sum::<f64>()
    };
    assert!(spread(&frames[300]) < 0.5 * spread(&frames[0]), "{} vs {}", spread(&frames[300]), spread(&frames[0]));
}

#[test]
fn cucker_smale_attends_to_everyone_with_weight_psi() {
    let s = scenario(4, "[controller]\nkind = \"cucker-smale\"\ngain = 2.0\nsigma = 0.5\nbeta = 1.0\n");
    let frame = World::new(&s, 7).frame().clone();
    let d = Agent::new(1, &s).decide(&frame).unwrap();
    assert_eq!(d.attention.edges.len(), 3);
    for e in &d.attention.edges {
        let (a, b) = (&frame.poses[1], &frame.poses[e.neighbour as usize]);
        let r2 = (a.x - b.x).powi(2) + (a.y - b.y).powi(2);
        assert!((e.weight - 2.0 / (0.25 + r2)).abs() < 1e-12);
    }
}

/// Agent 0 at the centre of a ring of `n` non-reactive agents, all heading +x except agent 0,
/// which is offset by `offset`.
fn ring_formation(n: usize, radius: f64, offset: f64, model: &str, gain: f64) -> Scenario {
    let mut poses = vec![(0.0, 0.0, offset)];
    for k in 0..n {
        let a = TAU * k as f64 / n as f64;
        poses.push((radius * a.cos(), radius * a.sin(), 0.0));
    }
    let extra = format!(
        "{}[controller]\nkind = \"none\"\n[render]\nmodel = \"{model}\"\n[[overrides]]\nagents = [0]\n[overrides.controller]\nkind = \"ma-wfi\"\ngain = {gain:?}\n",
        explicit(&poses)
    );
    scenario(n as u32 + 1, &extra)
}

#[test]
fn ma_wfi_turns_a_heading_offset_inside_a_moving_formation_back_to_zero() {
    for model in ["point", "disc"] {
        // The first harmonic is a₁ ≈ −μ v θ · (fraction of the ring that sees a neighbour).
        for offset in [0.2, -0.2] {
            let s = ring_formation(16, 0.6, offset, model, 40.0);
            let frame = World::new(&s, 1).frame().clone();
            let d = Agent::new(0, &s).decide(&frame).unwrap();
            assert!(d.command.omega * offset < 0.0, "{model}: offset {offset} gives ω = {}", d.command.omega);
            assert_eq!(d.attention.edges.len(), 16);
        }
        let s = ring_formation(16, 0.6, 0.2, model, 40.0);
        let frames = run(&s, 300);
        let theta = |k: usize| frames[k].poses[0].theta;
        assert!(theta(300).abs() < 0.2 * 0.2, "{model}: heading {} after 15 s", theta(300));
        // The others are non-reactive: they keep their straight line at v.
        assert!(frames[300].poses[1..].iter().all(|p| p.theta == 0.0 && p.v == 0.1 && p.omega == 0.0));
    }
}

#[test]
fn motion_camouflage_keeps_the_line_of_sight_direction_nearly_constant() {
    // A target crossing ahead on a straight line; the pursuer starts behind and to its right.
    let poses = [(0.0, 0.0, 0.3), (1.5, 1.0, -0.4)];
    let lambda = |f: &PoseFrame| (f.poses[1].y - f.poses[0].y).atan2(f.poses[1].x - f.poses[0].x);
    let drift = |kind: &str, gain: Option<f64>| {
        let gain = gain.map(|g| format!("gain = {g:?}\n")).unwrap_or_default();
        let extra = format!(
            "{}[render]\nmodel = \"point\"\n[controller]\nkind = \"{kind}\"\n{gain}[[overrides]]\nagents = [1]\n[overrides.controller]\nkind = \"none\"\n",
            explicit(&poses)
        );
        let frames = run(&scenario(2, &extra), 300);
        // After a 2 s transient, how far does the line of sight turn over the next 13 s?
        let l: Vec<f64> = frames[40..].iter().map(lambda).collect();
        l.iter().map(|x| wrap_angle(x - l[0]).abs()).fold(0.0, f64::max)
    };
    // Default gains: K_mc = 10, K = 0.1.
    let camouflage = drift("stmr-camouflage", None);
    let pursuit = drift("stmr-pursuit", None);
    assert!(camouflage < 0.05, "line of sight turned {camouflage} rad under camouflage");
    assert!(pursuit > 5.0 * camouflage, "pursuit {pursuit} vs camouflage {camouflage}");
    // A stiffer gain holds it tighter still.
    assert!(drift("stmr-camouflage", Some(40.0)) < 0.1 * camouflage);
}

#[test]
fn a_non_reactive_agent_keeps_its_velocity() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let s = scenario(3, "[controller]\nkind = \"none\"\n");
    let mut a = Agent::new(0, &s);
    for tick in 0..20 {
        let me = Pose {
            agent: 0,
            tick,
            stamp: 0.0,
            x: 0.0,
            y: 0.0,
            theta: rng.random_range(-PI..PI),
            v: rng.random_range(-0.2..0.2),
            omega: rng.random_range(-1.0..1.0),
        };
        let frame = PoseFrame { tick, stamp: 0.0, poses: vec![me, Pose { agent: 1, x: 1.0, ..me }] };
        let d = a.decide(&frame).unwrap();
        assert_eq!((d.command.v, d.command.omega), (me.v, me.omega));
        assert!(d.attention.edges.is_empty());
    }
}

#[test]
fn a_vision_range_hides_the_neighbours_beyond_it_in_every_model() {
    // Agent 0 at the origin heading +x; agent 1 on its left 1 m away, crossing fast; agent 2 on
    // its right 3 m away. With a 2 m range agent 0 sees only agent 1; with 0.5 m nobody.
    let poses = explicit(&[(0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -3.0, 0.0)]);
    for (kind, model) in
        [("stmr-pursuit", "point"), ("stmr-pursuit", "disc"), ("vicsek", "point"), ("cucker-smale", "point")]
    {
        let base = format!("{poses}[controller]\nkind = \"{kind}\"\nradius = 10.0\n[render]\nmodel = \"{model}\"\n");
        let frame = World::new(&scenario(3, &base), 1).frame().clone();
        let seen = |extra: &str| {
            let s = scenario(3, &format!("{base}{extra}"));
            let mut agent = Agent::new(0, &s);
            let d = agent.decide(&frame).unwrap();
            // What it attended to (every neighbour, for Vicsek and Cucker–Smale) and what its
            // retina imaged (STMR attends to one of them).
            let mut n: Vec<u32> = d.attention.edges.iter().map(|e| e.neighbour).collect();
            n.extend(agent.panorama().samples().iter().map(|x| x.neighbour));
            n.sort_unstable();
            n.dedup();
            n
        };
        let all = seen("");
        assert!(all.contains(&2), "{kind}/{model}: unlimited sees agent 2: {all:?}");
        let near = seen("[sensing]\nrange = 2.0\n");
        assert!(!near.contains(&2) && !near.is_empty(), "{kind}/{model} with 2 m: {near:?}");
        assert!(seen("[sensing]\nrange = 0.5\n").is_empty(), "{kind}/{model} with 0.5 m");
    }
    // The filter itself: itself kept, the rest by distance, order kept.
    let frame = World::new(&scenario(3, &poses), 1).frame().clone();
    let ids = |f: PoseFrame| f.poses.iter().map(|p| p.agent).collect::<Vec<_>>();
    assert_eq!(ids(stmr_agent::within(&frame, 0, 2.0)), vec![0, 1]);
    assert_eq!(ids(stmr_agent::within(&frame, 2, 3.0)), vec![0, 2]);
    assert_eq!(ids(stmr_agent::within(&frame, 1, 1e-3)), vec![1]);
}
