//! Each law's attention edges carry the feedback term it took from that neighbour, checked
//! against the law itself: Vicsek's share of the averaged heading difference, Cucker–Smale's
//! (λ/N)·ψ(r)·|vⱼ − vᵢ| (the whole of v̇ᵢ with one neighbour), MA-WFI's shares of a₁ (they sum to
//! ω), and STMR's |ω| of the tracked target. The coupling weights stay what they were.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use stmr_agent::Agent;
use stmr_agent::controllers::wfi_shares;
use stmr_agent::perception::Panorama;
use stmr_config::Scenario;
use stmr_proto::{AttentionEdge, Pose, PoseFrame, wrap_angle};

fn scenario(n: u32, extra: &str) -> Scenario {
    let text = format!("name = \"f\"\nagents = {n}\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n{extra}");
    Scenario::from_toml_str(&text, "feedback.toml").unwrap()
}

/// Tick 0 of agents at `(x, y, θ, v, ω)`.
fn frame(at: &[(f64, f64, f64, f64, f64)]) -> PoseFrame {
    let poses = (0u32..)
        .zip(at)
        .map(|(agent, &(x, y, theta, v, omega))| Pose { agent, tick: 0, stamp: 0.0, x, y, theta, v, omega })
        .collect();
    PoseFrame { tick: 0, stamp: 0.0, poses }
}

fn edges_of(s: &Scenario, f: &PoseFrame) -> (f64, Vec<AttentionEdge>) {
    let d = Agent::new(0, s).decide(f).unwrap();
    (d.command.omega, d.attention.edges)
}

#[test]
fn vicsek_reports_each_neighbours_share_of_the_averaged_heading_difference() {
    let s = scenario(4, "[controller]\nkind = \"vicsek\"\ngain = 0.8\nradius = 1.0\n");
    // Two neighbours within R (headings +0.15 and −0.1 from the viewer's 0.3), one outside.
    let f = frame(&[
        (0.0, 0.0, 0.3, 0.1, 0.0),
        (0.5, 0.0, 0.45, 0.1, 0.0),
        (0.0, 0.6, 0.2, 0.1, 0.0),
        (3.0, 0.0, -2.0, 0.1, 0.0),
    ]);
    let (omega, edges) = edges_of(&s, &f);
    assert_eq!(edges.iter().map(|e| e.neighbour).collect::<Vec<_>>(), [1, 2]);
    assert!(edges.iter().all(|e| e.weight == 1.0), "{edges:?}");
    // |Nᵢ| = 3 (self included): K·|Δθ| / 3.
    let want = [0.8 * wrap_angle(0.45 - 0.3).abs() / 3.0, 0.8 * wrap_angle(0.2 - 0.3).abs() / 3.0];
    for (e, w) in edges.iter().zip(want) {
        assert!((e.feedback - w).abs() < 1e-15, "{edges:?}");
    }
    // The signed shares are ω to first order in the heading differences (here within 1 %).
    let signed = 0.8 * (wrap_angle(0.45 - 0.3) + wrap_angle(0.2 - 0.3)) / 3.0;
    assert!((signed - omega).abs() < 0.01 * omega.abs(), "{signed} vs ω = {omega}");
    // Aligned neighbours: still coupled, no feedback.
    let aligned = frame(&[(0.0, 0.0, 0.3, 0.1, 0.0), (0.5, 0.0, 0.3, 0.1, 0.0)]);
    let (_, edges) = edges_of(&scenario(2, "[controller]\nkind = \"vicsek\"\n"), &aligned);
    assert_eq!((edges[0].weight, edges[0].feedback), (1.0, 0.0));
}

#[test]
fn cucker_smale_reports_its_alignment_term_which_with_one_neighbour_is_the_whole_acceleration() {
    let (k, sigma, beta, coupling) = (1.5, 0.8, 0.3, 2.0);
    let extra = format!(
        "[controller]\nkind = \"cucker-smale\"\ngain = {k}\nsigma = {sigma}\nbeta = {beta}\ncoupling = {coupling}\n"
    );
    let s = scenario(2, &extra);
    let (me, other) = ((0.0, 0.0, 0.2, 0.1, 0.0), (1.0, 0.5, 1.4, 0.15, 0.0));
    let f = frame(&[me, other]);
    let (edges, u) = {
        let (u, edges) = stmr_agent::controllers::cucker_smale(&f.poses[0], &f.poses, k, sigma, beta, coupling, s.dt);
        (edges, u)
    };
    let psi = k / (sigma * sigma + 1.25_f64).powf(beta);
    let dv = (0.15 * 1.4_f64.cos() - 0.1 * 0.2_f64.cos(), 0.15 * 1.4_f64.sin() - 0.1 * 0.2_f64.sin());
    assert_eq!(edges.len(), 1);
    assert!((edges[0].weight - psi).abs() < 1e-15, "{edges:?}");
    // (λ/N)·ψ·|vⱼ − vᵢ| with N = 2 agents in the frame.
    let want = coupling / 2.0 * psi * dv.0.hypot(dv.1);
    assert!((edges[0].feedback - want).abs() < 1e-15, "{} vs {want}", edges[0].feedback);
    // With one neighbour it is the whole of v̇ᵢ: |u − vᵢ| / dt.
    let (vx, vy) = (0.1 * 0.2_f64.cos(), 0.1 * 0.2_f64.sin());
    let accel = (u.0 - vx).hypot(u.1 - vy) / s.dt;
    assert!((edges[0].feedback - accel).abs() < 1e-12 * accel, "{} vs {accel}", edges[0].feedback);
    // The agent reports the same edges as the law.
    assert_eq!(edges_of(&s, &f).1, edges);
    // Equal velocities: coupled as strongly, no feedback.
    let (_, edges) = edges_of(&s, &frame(&[me, (1.0, 0.5, 0.2, 0.1, 0.0)]));
    assert_eq!(edges[0].feedback, 0.0);
    assert!((edges[0].weight - psi).abs() < 1e-15);
}

#[test]
fn ma_wfi_reports_each_neighbours_share_of_the_wide_field_feedback_and_the_shares_sum_to_omega() {
    // A viewer turning (so the background flow is not zero) among four neighbours, one of them
    // hidden behind another on the disc ring.
    let at = [
        (0.0, 0.0, 0.1, 0.1, 0.3),
        (1.0, 0.2, 2.0, 0.1, 0.0),
        (-0.6, 0.9, -1.0, 0.12, 0.1),
        (0.2, -1.3, 0.5, 0.08, 0.0),
        (2.0, 0.4, 0.0, 0.1, 0.0), // behind agent 1 in the disc model
    ];
    let f = frame(&at);
    for model in ["disc", "point"] {
        let s = scenario(5, &format!("[controller]\nkind = \"ma-wfi\"\ngain = 40\n[render]\nmodel = \"{model}\"\n"));
        let (omega, edges) = edges_of(&s, &f);
        let mut panorama = Panorama::new(&s.render);
        panorama.render(&f.poses[0], &f.poses);
        let shares = wfi_shares(panorama.samples(), panorama.background_flow(), s.render.pixels);
        assert_eq!(
            edges.iter().map(|e| e.neighbour).collect::<Vec<_>>(),
            shares.iter().map(|s| s.0).collect::<Vec<_>>()
        );
        for (e, (_, share)) in edges.iter().zip(&shares) {
            assert_eq!(e.weight, 1.0);
            assert_eq!(e.feedback, (40.0 * share).abs(), "{model}");
        }
        // The signed shares add up to ω = K·a₁ (the background's own term is 0 on a whole ring).
        let sum: f64 = shares.iter().map(|s| 40.0 * s.1).sum();
        assert!((sum - omega).abs() < 1e-12 * omega.abs().max(1.0), "{model}: {sum} vs ω = {omega}");
        assert!(omega.abs() > 1e-3, "{model}: the case must turn the agent");
        let seen: Vec<u32> = edges.iter().map(|e| e.neighbour).collect();
        if model == "disc" {
            assert!(!seen.contains(&4), "{seen:?}: agent 4 is hidden");
        } else {
            assert_eq!(seen, [1, 2, 3, 4]);
        }
    }
}

#[test]
fn stmr_reports_the_turn_rate_its_tracked_target_commands() {
    let at = [(0.0, 0.0, 0.0, 0.1, 0.05), (1.0, 0.4, 1.0, 0.1, 0.0), (-1.5, -1.0, 2.0, 0.1, 0.0)];
    for kind in ["stmr-pursuit", "stmr-camouflage"] {
        let s = scenario(3, &format!("[controller]\nkind = \"{kind}\"\n"));
        let (omega, edges) = edges_of(&s, &frame(&at));
        assert_eq!(edges.len(), 1, "{kind}");
        assert!(omega.abs() > 1e-4 && omega.abs() < s.limits.omega_max, "{kind}: ω = {omega} (unsaturated)");
        assert_eq!((edges[0].weight, edges[0].feedback), (1.0, omega.abs()), "{kind}");
    }
}
