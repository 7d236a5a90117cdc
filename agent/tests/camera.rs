//! `render.flow = "image"`: the agents measure optic flow on rendered camera lines. Checked here:
//! the camera takes frames at its own rate and holds its flow in between; its runs are
//! reproducible and its noise is its own stream; a swarm under it still steers; and its STMD
//! picks the analytic STMD's neighbour on most frames of the paper's 20-agent set-up, less often
//! as the resolution falls.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use stmr_agent::Agent;
use stmr_agent::perception::camera::StmdAgreement;
use stmr_config::Scenario;
use stmr_proto::PoseFrame;
use stmr_world::World;

const PAPER_SIM_20: &str = include_str!("../../proto/config/scenarios/paper-sim-20.toml");

fn scenario(extra: &str) -> Scenario {
    let text = format!(
        "name = \"cam\"\nagents = 5\ndt = 0.05\nduration = 3.0\nspeed = 0.11\n[initial]\nkind = \"square\"\nside = 2.0\n{extra}"
    );
    Scenario::from_toml_str(&text, "camera.toml").unwrap()
}

/// Every agent's decisions over the run, with the world moved by them.
fn run(s: &Scenario) -> Vec<Vec<stmr_agent::Decision>> {
    let mut world = World::new(s, s.seed);
    let mut agents: Vec<Agent> = (0..s.agents).map(|id| Agent::new(id, s)).collect();
    let mut out = Vec::new();
    for _ in 0..s.ticks() {
        let frame = world.frame().clone();
        let decisions: Vec<_> = agents.iter_mut().map(|a| a.decide(&frame).unwrap()).collect();
        world.step(|id| decisions.get(id as usize).map(|d| d.command));
        out.push(decisions);
    }
    out
}

#[test]
fn the_camera_takes_frames_at_its_rate_and_holds_its_flow_between_them() {
    let s = scenario("[render]\nflow = \"image\"\n[camera]\nrate = 10.0\n");
    let mut world = World::new(&s, 3);
    let mut agent = Agent::new(0, &s);
    let mut flows: Vec<Vec<f64>> = Vec::new();
    for _ in 0..12 {
        let frame = world.frame().clone();
        let d = agent.decide(&frame).unwrap();
        flows.push(agent.eye().unwrap().measured().to_vec());
        world.step(|_| Some(d.command));
    }
    // Frames at ticks 0, 2, 4, …: nothing measured before the second, then a new flow on each
    // even tick, held on the odd one after it.
    assert!(flows[0].is_empty() && flows[1].is_empty());
    for k in (2..12).step_by(2) {
        assert_eq!(flows[k].len(), 640, "tick {k}");
        assert_eq!(flows[k], flows[k + 1], "tick {} holds tick {k}'s flow", k + 1);
        if k > 2 {
            assert_ne!(flows[k], flows[k - 2], "tick {k} took a new frame");
        }
    }
}

#[test]
fn camera_runs_are_reproducible_and_the_noise_is_the_cameras_own_stream() {
    let s = scenario("[render]\nflow = \"image\"\n");
    let a = run(&s);
    assert_eq!(a, run(&s), "the same scenario decides the same");
    let mut other = s.clone();
    other.camera.seed = Some(99);
    let b = run(&other);
    assert_ne!(a, b, "another camera noise stream decides otherwise");
    // A noiseless camera on a blank-walled world is still another run, and just as repeatable.
    let mut clean = s.clone();
    clean.camera.noise = 0.0;
    assert_eq!(run(&clean), run(&clean));
    // The analytic run is not the camera's.
    let mut analytic = s.clone();
    analytic.render.flow = stmr_config::scenario::FlowForm::Physical;
    assert_ne!(run(&analytic), a);
}

#[test]
fn a_swarm_steering_on_camera_flow_tracks_neighbours_and_turns() {
    for kind in ["stmr-pursuit", "stmr-camouflage"] {
        let s = scenario(&format!("[controller]\nkind = \"{kind}\"\n[render]\nflow = \"image\"\n"));
        let decisions = run(&s);
        let ticks = decisions.len();
        let tracked = decisions.iter().flatten().filter(|d| d.attention.stmd.unwrap().target.is_some()).count();
        let turning = decisions.iter().flatten().filter(|d| d.command.omega.abs() > 1e-6).count();
        // Only the first tick (one frame, no flow yet) sees nothing.
        assert!(tracked as f64 >= 0.9 * (5 * ticks) as f64, "{kind}: {tracked} of {} agent-ticks track", 5 * ticks);
        assert!(turning as f64 >= 0.5 * (5 * ticks) as f64, "{kind}: {turning} agent-ticks turn");
    }
}

/// The paper's 20-agent set-up (Fig. sim1a, seed 1) moved by analytic agents for `seconds`;
/// every frame.
fn paper_frames(seconds: f64) -> (Scenario, Vec<PoseFrame>) {
    let mut s = Scenario::from_toml_str(PAPER_SIM_20, "paper-sim-20.toml").unwrap();
    s.duration = seconds;
    let mut world = World::new(&s, s.seed);
    let mut agents: Vec<Agent> = (0..s.agents).map(|id| Agent::new(id, &s)).collect();
    let mut frames = Vec::new();
    for _ in 0..s.ticks() {
        let frame = world.frame().clone();
        let commands: Vec<_> = agents.iter_mut().map(|a| a.decide(&frame).unwrap().command).collect();
        world.step(|id| commands.get(id as usize).copied());
        frames.push(frame);
    }
    (s, frames)
}

fn agreement(s: &Scenario, frames: &[PoseFrame], pixels: u32, noise: f64) -> StmdAgreement {
    let mut s = s.clone();
    s.camera.pixels = pixels;
    s.camera.noise = noise;
    let mut a = StmdAgreement::new(&s);
    for f in frames {
        a.observe(f);
    }
    a
}

#[test]
fn the_camera_stmd_picks_the_analytic_stmds_neighbour_on_most_frames_of_the_paper_set_up() {
    let (s, frames) = paper_frames(5.0);
    let fine = agreement(&s, &frames, 1440, 0.0);
    let robots = agreement(&s, &frames, 640, 0.01);
    let coarse = agreement(&s, &frames, 90, 0.01);
    for (label, a) in [("P = 1440", &fine), ("P = 640", &robots), ("P = 90", &coarse)] {
        // 20 agents, 99 frames with a flow each.
        assert_eq!(a.compared, 20 * 99, "{label}");
        eprintln!("{label}: {:.3} agree, {} unseen", a.fraction(), a.unseen);
    }
    assert!(fine.fraction() >= 0.85, "P = 1440, no noise: {:.3}", fine.fraction());
    assert!(robots.fraction() >= 0.75, "P = 640, robots' noise: {:.3}", robots.fraction());
    assert!(coarse.fraction() < robots.fraction(), "P = 90 must agree less than P = 640");
}

/// Tick `tick` of a viewer at the origin turning at `omega` (its heading as the world would have
/// it then) among three still neighbours.
fn turning_frame(tick: u64, omega: f64) -> PoseFrame {
    let theta = 0.3 + omega * 0.05 * tick as f64;
    let still = |agent, x, y, theta| stmr_proto::Pose { agent, tick, stamp: 0.0, x, y, theta, v: 0.0, omega: 0.0 };
    let viewer = stmr_proto::Pose { theta, omega, ..still(0, 0.0, 0.0, 0.0) };
    PoseFrame {
        tick,
        stamp: 0.0,
        poses: vec![viewer, still(1, 1.0, 0.3, 1.0), still(2, -0.6, 0.8, 0.0), still(3, 0.2, -1.1, 2.0)],
    }
}

/// The median flow the agent's STMD candidates (the pixels on its neighbours) carry.
fn median_on_neighbours(agent: &Agent) -> f64 {
    let mut f: Vec<f64> = agent.panorama().samples().iter().map(|s| s.flow).collect();
    assert!(f.len() > 30, "{} pixels on neighbours", f.len());
    f.sort_by(f64::total_cmp);
    f[f.len() / 2]
}

#[test]
fn a_turning_viewer_measures_minus_its_turn_rate_on_still_neighbours_unless_it_derotates() {
    for (derotate, want) in [(false, -0.4), (true, 0.0)] {
        let s = scenario(&format!(
            "[controller]\nkind = \"stmr-camouflage\"\n[render]\nflow = \"image\"\n[camera]\nnoise = 0.0\nderotate = {derotate}\n"
        ));
        let mut agent = Agent::new(0, &s);
        agent.decide(&turning_frame(0, 0.4)).unwrap();
        agent.decide(&turning_frame(1, 0.4)).unwrap();
        let one = median_on_neighbours(&agent);
        // A lost frame: tick 2 never arrives, and tick 3's flow is over the 0.1 s since tick 1.
        agent.decide(&turning_frame(3, 0.4)).unwrap();
        let two = median_on_neighbours(&agent);
        for (label, got) in [("one tick", one), ("two ticks", two)] {
            assert!((got - want).abs() < 0.02, "derotate {derotate}, over {label}: {got} rad/s, want {want}");
        }
    }
}

#[test]
fn laws_that_do_not_look_decide_the_same_with_a_camera_and_ma_wfi_integrates_its_measured_ring() {
    for kind in ["vicsek", "cucker-smale", "none"] {
        let analytic = scenario(&format!("[controller]\nkind = \"{kind}\"\n"));
        let mut camera = analytic.clone();
        camera.render.flow = stmr_config::scenario::FlowForm::Image;
        assert_eq!(run(&analytic), run(&camera), "{kind}");
    }
    let s = scenario("[controller]\nkind = \"ma-wfi\"\n[render]\nflow = \"image\"\n");
    let decisions = run(&s);
    let all = || decisions.iter().flatten();
    assert!(all().all(|d| d.command.omega.is_finite() && d.command.v.is_finite()));
    // From the second frame on every agent sees some of the other four on its ring (one may
    // hide another), and turns.
    let mut seen = [0usize; 5];
    for d in all().skip(5) {
        seen[d.attention.edges.len()] += 1;
    }
    assert_eq!(seen[0], 0, "{seen:?}");
    assert!(all().filter(|d| d.command.omega != 0.0).count() as f64 >= 0.9 * all().count() as f64);
    let mut analytic = s.clone();
    analytic.render.flow = stmr_config::scenario::FlowForm::Physical;
    assert_ne!(run(&analytic), decisions, "MA-WFI's ring is the measured one");
}
