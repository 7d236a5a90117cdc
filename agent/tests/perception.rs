//! Perception checked against independent truth: finite differences of the imaged point's
//! bearing, closed forms for pure rotation and translation, and the point model as the ρ → 0
//! limit of the disc model.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_agent::perception::{Panorama, Sample, stmd};
use stmr_config::scenario::{FlowForm, Render, RenderModel};
use stmr_proto::{Pose, wrap_angle};

fn pose(agent: u32, x: f64, y: f64, theta: f64, v: f64, omega: f64) -> Pose {
    Pose { agent, tick: 0, stamp: 0.0, x, y, theta, v, omega }
}

fn render(model: RenderModel, pixels: u32, radius: f64, flow: FlowForm) -> Render {
    Render { model, pixels, radius, flow }
}

/// A viewer (id 0) and `n` neighbours at least `gap` from the viewer and from each other.
fn random_scene(rng: &mut ChaCha8Rng, n: u32, gap: f64) -> Vec<Pose> {
    let mut poses = vec![pose(
        0,
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-PI..PI),
        rng.random_range(-0.22..0.22),
        rng.random_range(-2.0..2.0),
    )];
    while poses.len() <= n as usize {
        let (x, y) = (rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        if poses.iter().all(|p| (p.x - x).hypot(p.y - y) > gap) {
            let id = poses.len() as u32;
            poses.push(pose(
                id,
                x,
                y,
                rng.random_range(-PI..PI),
                rng.random_range(-0.22..0.22),
                rng.random_range(-2.0..2.0),
            ));
        }
    }
    poses
}

/// Body bearing, from the viewer advanced by `h` seconds, of the material point of `target` that
/// sits at (qx, qy) at time 0 (everything moving with its instantaneous velocities).
fn bearing_after(viewer: &Pose, target: &Pose, qx: f64, qy: f64, h: f64) -> f64 {
    let (ax, ay) = (viewer.x + h * viewer.v * viewer.theta.cos(), viewer.y + h * viewer.v * viewer.theta.sin());
    let heading = viewer.theta + h * viewer.omega;
    let (bx, by) = (target.x + h * target.v * target.theta.cos(), target.y + h * target.v * target.theta.sin());
    let (c, s) = ((target.omega * h).cos(), (target.omega * h).sin());
    let (rx, ry) = (qx - target.x, qy - target.y);
    let (px, py) = (bx + c * rx - s * ry, by + s * rx + c * ry);
    wrap_angle((py - ay).atan2(px - ax) - heading)
}

#[test]
fn flow_matches_a_central_difference_of_the_imaged_points_bearing() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let h = 1e-5;
    let mut checked = 0;
    for case in 0..200 {
        let model = if case % 2 == 0 { RenderModel::Disc } else { RenderModel::Point };
        let scene = random_scene(&mut rng, 8, 0.3);
        let mut pano = Panorama::new(&render(model, 360, 0.1, FlowForm::Physical));
        pano.render(&scene[0], &scene);
        assert!(!pano.samples().is_empty());
        for s in pano.samples() {
            let target = &scene[s.neighbour as usize];
            let fd = wrap_angle(
                bearing_after(&scene[0], target, s.qx, s.qy, h) - bearing_after(&scene[0], target, s.qx, s.qy, -h),
            ) / (2.0 * h);
            assert!((fd - s.flow).abs() <= 1e-6, "case {case} {model:?}: flow {} vs finite difference {fd}", s.flow);
            checked += 1;
        }
    }
    assert!(checked > 2000, "{checked}");
}

#[test]
fn pure_rotation_in_a_static_world_is_minus_theta_dot_everywhere() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for model in [RenderModel::Disc, RenderModel::Point] {
        let mut scene = random_scene(&mut rng, 10, 0.3);
        for p in &mut scene {
            p.v = 0.0;
            p.omega = 0.0;
        }
        scene[0].omega = 0.7;
        let mut pano = Panorama::new(&render(model, 360, 0.1, FlowForm::Physical));
        pano.render(&scene[0], &scene);
        for s in pano.samples() {
            assert_eq!(s.flow, -0.7, "{model:?} {s:?}");
        }
        if model == RenderModel::Disc {
            assert_eq!(pano.ring_flow().len(), 360);
            assert!(pano.ring_flow().iter().all(|&f| f == -0.7));
            assert!(pano.samples().len() > 10 && pano.samples().len() < 360);
        }
    }
}

#[test]
fn neighbour_on_the_left_of_a_translating_viewer_moves_backwards_ccw() {
    // Viewer at the origin heading +x at 0.1 m/s; a static neighbour 1 m to its left (γ = +90°)
    // drifts towards the rear, i.e. γ increases: physical flow +v/r. The printed Eq. 2 gives −v/r.
    let viewer = pose(0, 0.0, 0.0, 0.0, 0.1, 0.0);
    let left = pose(1, 0.0, 1.0, 1.0, 0.0, 0.0);
    for (form, sign) in [(FlowForm::Physical, 1.0), (FlowForm::Printed, -1.0)] {
        let mut point = Panorama::new(&render(RenderModel::Point, 360, 0.0, form));
        point.render(&viewer, &[viewer, left]);
        let s = point.samples()[0];
        assert!((s.gamma - FRAC_PI_2).abs() < 1e-15);
        assert!((s.flow - sign * 0.1).abs() < 1e-15, "{form:?}: {}", s.flow);
        let mut disc = Panorama::new(&render(RenderModel::Disc, 360, 0.1, form));
        disc.render(&viewer, &[viewer, left]);
        let peak = stmd(disc.samples()).unwrap();
        assert!(peak.gamma > 1.3 && peak.gamma < 1.85, "{peak:?}");
        assert!(peak.flow * sign > 0.09, "{form:?}: {peak:?}");
    }
    // Same geometry on the right (γ = −90°): the neighbour drifts clockwise, flow −v/r.
    let right = pose(1, 0.0, -1.0, 0.0, 0.0, 0.0);
    let mut point = Panorama::new(&render(RenderModel::Point, 360, 0.0, FlowForm::Physical));
    point.render(&viewer, &[viewer, right]);
    assert!((point.samples()[0].flow + 0.1).abs() < 1e-15);
}

#[test]
fn printed_form_is_eq_2_literally_body_azimuth_and_target_spin() {
    // Viewer heading +y at 0.1 m/s; a static neighbour 1 m to its left, at body γ = +π/2 and
    // world bearing β = π. Eq. 2 as printed: μ{Δẋ sin γ − Δẏ cos γ} = (0·1 − (−0.1)·0) = 0
    // (with β in place of γ it would be −0.1). The physical flow is +v/r as for any heading.
    let viewer = pose(0, 0.0, 0.0, FRAC_PI_2, 0.1, 0.0);
    let left = pose(1, -1.0, 0.0, 0.0, 0.0, 0.0);
    let flow = |form, target: Pose| {
        let mut point = Panorama::new(&render(RenderModel::Point, 360, 0.0, form));
        point.render(&viewer, &[viewer, target]);
        point.samples()[0]
    };
    let printed = flow(FlowForm::Printed, left);
    assert!((printed.gamma - FRAC_PI_2).abs() < 1e-15);
    assert!(printed.flow.abs() < 1e-15, "{printed:?}");
    assert!((flow(FlowForm::Physical, left).flow - 0.1).abs() < 1e-15);
    // −μθ̇_b: a target 2 m away turning at 0.5 rad/s adds −0.25 to the printed flow; the
    // physical flow of its centre does not see the spin.
    let spinning = pose(1, -2.0, 0.0, 0.0, 0.0, 0.5);
    assert!((flow(FlowForm::Printed, spinning).flow + 0.25).abs() < 1e-15);
    assert!((flow(FlowForm::Physical, spinning).flow - 0.05).abs() < 1e-15);
}

#[test]
fn disc_model_tends_to_the_point_model_as_the_radius_vanishes() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let half_pixel = PI / 360.0;
    let mut lost = 0;
    for _ in 0..100 {
        let scene = random_scene(&mut rng, 12, 0.3);
        let mut point = Panorama::new(&render(RenderModel::Point, 360, 0.0, FlowForm::Physical));
        let mut disc = Panorama::new(&render(RenderModel::Disc, 360, 1e-7, FlowForm::Physical));
        point.render(&scene[0], &scene);
        disc.render(&scene[0], &scene);
        for p in point.samples() {
            let on_b: Vec<&Sample> = disc.samples().iter().filter(|s| s.neighbour == p.neighbour).collect();
            if on_b.is_empty() {
                // Only a nearer neighbour in the same pixel(s) may hide it: a pixel shows one thing.
                let hidden = point
                    .samples()
                    .iter()
                    .any(|q| q.range < p.range && wrap_angle(q.gamma - p.gamma).abs() < 2.0 * half_pixel);
                assert!(hidden, "neighbour {} lost by the disc model", p.neighbour);
                lost += 1;
            }
            for s in on_b {
                assert!((s.flow - p.flow).abs() < 1e-5, "{s:?} vs {p:?}");
                assert!(wrap_angle(s.gamma - p.gamma).abs() <= half_pixel + 1e-9, "{s:?} vs {p:?}");
            }
        }
        let (dp, pp) = (stmd(disc.samples()).unwrap(), stmd(point.samples()).unwrap());
        let mut flows: Vec<f64> = point.samples().iter().map(|s| s.flow.abs()).collect();
        flows.sort_by(|a, b| b.total_cmp(a));
        let top_hidden = !disc.samples().iter().any(|s| s.neighbour == pp.neighbour);
        if flows[0] - flows[1] > 1e-4 && !top_hidden {
            assert_eq!(dp.neighbour, pp.neighbour);
        }
    }
    // Two of 12 uniform bearings share a 1° pixel with probability ≈ 66/360 per scene, so about
    // 18 of the 1200 are expected hidden; far more would mean discs are lost, not occluded.
    assert!(lost < 45, "{lost} of 1200 neighbours hidden: too many for 1e-7 m discs");
}

#[test]
fn nearer_discs_occlude_farther_ones_and_small_far_discs_are_not_lost() {
    let viewer = pose(0, 0.0, 0.0, 0.0, 0.1, 0.0);
    let near = pose(1, 1.0, 0.0, 0.0, 0.0, 0.0);
    let hidden = pose(2, 2.0, 0.0, 0.0, 0.0, 0.0);
    let mut pano = Panorama::new(&render(RenderModel::Disc, 360, 0.1, FlowForm::Physical));
    pano.render(&viewer, &[viewer, near, hidden]);
    assert!(pano.samples().iter().all(|s| s.neighbour == 1));
    // The near disc subtends 2·asin(0.1) ≈ 11.5°: 11 or 12 pixels.
    let n = pano.samples().len();
    assert!((11..=13).contains(&n), "{n}");
    let peeking = pose(2, 2.0, 0.5, 0.0, 0.0, 0.0);
    pano.render(&viewer, &[viewer, near, peeking]);
    assert!(pano.samples().iter().any(|s| s.neighbour == 2));
    // 60 m away a 0.1 m disc subtends 0.19°, less than one pixel: still seen.
    let far = pose(3, 0.0, 60.0, 0.0, 0.0, 0.0);
    pano.render(&viewer, &[viewer, far]);
    assert!(!pano.samples().is_empty());
    assert!(pano.samples().iter().all(|s| (s.gamma - FRAC_PI_2).abs() < TAU / 360.0));
    // A viewer inside a neighbour's disc sees it on every pixel, at the exit range.
    let over = pose(4, 0.05, 0.0, 0.0, 0.0, 0.0);
    pano.render(&viewer, &[viewer, over]);
    assert_eq!(pano.samples().len(), 360);
    assert!(pano.samples().iter().all(|s| s.range > 0.0 && s.range <= 0.15 + 1e-12));
}

#[test]
fn stmd_picks_the_largest_magnitude_with_the_documented_ties() {
    let s = |gamma: f64, flow: f64, neighbour: u32| Sample { gamma, flow, neighbour, range: 1.0, qx: 0.0, qy: 0.0 };
    assert!(stmd(&[]).is_none());
    assert_eq!(stmd(&[s(0.1, 0.2, 1), s(0.2, -0.5, 2), s(0.3, 0.4, 3)]).unwrap().neighbour, 2);
    // Equal magnitude: smaller |γ| wins, whatever the sign of the flow.
    assert_eq!(stmd(&[s(0.5, 0.4, 1), s(-0.2, -0.4, 2)]).unwrap().neighbour, 2);
    // Equal |γ| too: lower id wins, in either input order.
    assert_eq!(stmd(&[s(0.2, 0.4, 7), s(-0.2, 0.4, 3)]).unwrap().neighbour, 3);
    assert_eq!(stmd(&[s(-0.2, 0.4, 3), s(0.2, 0.4, 7)]).unwrap().neighbour, 3);
}
