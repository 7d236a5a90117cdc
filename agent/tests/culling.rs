//! The grid renderer and the point model's bounded STMD search against the plain renderer:
//! bit for bit, on swarms chosen to break a shortcut (dense and sparse, clustered, on a line,
//! coincident and overlapping discs, a viewer inside a disc, shuffled slots, non-finite values,
//! every pixel count and both flow forms), for single frames and over moving sequences (the
//! renderer keeps what it saw last frame to order its work). Each case also checks that the
//! shortcut skipped work, so that a renderer which never culls cannot pass.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::f64::consts::PI;

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_agent::perception::{Panorama, Sample, Scene, stmd};
use stmr_config::scenario::{FlowForm, Render, RenderModel};
use stmr_proto::Pose;

fn render(model: RenderModel, pixels: u32, radius: f64, flow: FlowForm) -> Render {
    Render { model, pixels, radius, flow }
}

fn bits(s: &Sample) -> [u64; 6] {
    [s.gamma.to_bits(), s.flow.to_bits(), u64::from(s.neighbour), s.range.to_bits(), s.qx.to_bits(), s.qy.to_bits()]
}

/// Shapes of swarm that stress different parts of the culling.
#[derive(Debug, Clone, Copy)]
enum Shape {
    /// Uniform in a square at the paper's density (≈ 2.2 per m²).
    Uniform,
    /// A few tight clusters far apart.
    Clusters,
    /// Everyone on one line (a degenerate grid).
    Line,
    /// Discs overlapping and some exactly coincident (equal ranges: ties between slots).
    Piled,
    /// Sparse: most of the ring sees nothing.
    Sparse,
}

fn swarm(rng: &mut ChaCha8Rng, shape: Shape, n: usize, radius: f64) -> Vec<Pose> {
    let side = (n as f64 / 2.2).sqrt();
    let mut poses: Vec<Pose> = (0..n)
        .map(|i| {
            let (x, y) = match shape {
                Shape::Uniform => (rng.random_range(0.0..side), rng.random_range(0.0..side)),
                Shape::Clusters => {
                    let c = (i % 4) as f64;
                    (40.0 * c + rng.random_range(-1.0..1.0), 10.0 * c + rng.random_range(-1.0..1.0))
                }
                Shape::Line => (rng.random_range(0.0..side * side / 4.0), 0.5),
                Shape::Piled => {
                    let k = rng.random_range(0..(n / 3).max(1)) as f64;
                    (k * radius * 0.7, (k * 0.37).sin() * radius)
                }
                Shape::Sparse => (rng.random_range(0.0..20.0 * side), rng.random_range(0.0..20.0 * side)),
            };
            Pose {
                agent: i as u32,
                tick: 0,
                stamp: 0.0,
                x,
                y,
                theta: rng.random_range(-PI..PI),
                v: rng.random_range(-0.22..0.22),
                omega: rng.random_range(-2.0..2.0),
            }
        })
        .collect();
    if matches!(shape, Shape::Piled) {
        // A viewer inside another's disc, and exact duplicates.
        poses[1].x = poses[0].x + radius * 0.5;
        poses[1].y = poses[0].y;
        let (x, y) = (poses[2].x, poses[2].y);
        poses[3].x = x;
        poses[3].y = y;
    }
    poses
}

/// Render every viewer of `poses` both ways and compare; returns (discs drawn with the grid,
/// discs drawn plainly).
fn compare_discs(poses: &[Pose], r: &Render, viewers: usize, grid: &mut Panorama, label: &str) -> (u64, u64) {
    let scene = Scene::new(poses);
    let mut plain = Panorama::new(r);
    let (mut culled, mut all) = (0, 0);
    for viewer in poses.iter().take(viewers) {
        plain.render_plain(viewer, poses);
        // Alternate the caller's grid and the panorama's own.
        if viewer.agent % 2 == 0 {
            grid.render_in(viewer, poses, Some(&scene));
        } else {
            grid.render(viewer, poses);
        }
        let (a, b): (Vec<_>, Vec<_>) =
            (grid.samples().iter().map(bits).collect(), plain.samples().iter().map(bits).collect());
        assert_eq!(a, b, "{label}: viewer {} samples differ", viewer.agent);
        let (fa, fb): (Vec<u64>, Vec<u64>) = (
            grid.ring_flow().iter().map(|f| f.to_bits()).collect(),
            plain.ring_flow().iter().map(|f| f.to_bits()).collect(),
        );
        assert_eq!(fa, fb, "{label}: viewer {} ring flow differs", viewer.agent);
        assert_eq!(grid.stats().grid_poses as usize, poses.len(), "{label}: the grid was not used");
        culled += u64::from(grid.stats().discs_drawn);
        all += u64::from(plain.stats().discs_drawn);
    }
    (culled, all)
}

#[test]
fn grid_discs_are_the_plain_renderers_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_c011);
    let shapes = [Shape::Uniform, Shape::Clusters, Shape::Line, Shape::Piled, Shape::Sparse];
    for (case, &(n, pixels, radius)) in
        [(64, 360, 0.1), (200, 90, 0.1), (500, 360, 0.1), (300, 1440, 0.05), (150, 360, 0.5), (1000, 360, 0.1)]
            .iter()
            .enumerate()
    {
        for &shape in &shapes {
            for form in [FlowForm::Physical, FlowForm::Printed] {
                let r = render(RenderModel::Disc, pixels, radius, form);
                let mut poses = swarm(&mut rng, shape, n, radius);
                if case % 2 == 1 {
                    // Slots in no particular order of id.
                    poses.shuffle(&mut rng);
                }
                let label = format!("N={n} P={pixels} ρ={radius} {shape:?} {form:?}");
                let mut grid = Panorama::new(&r);
                let (culled, all) = compare_discs(&poses, &r, 40, &mut grid, &label);
                if matches!(shape, Shape::Uniform) && n >= 500 {
                    assert!(culled * 4 < all, "{label}: the grid drew {culled} of {all} discs");
                }
            }
        }
    }
}

#[test]
fn a_panorama_reused_over_a_moving_swarm_stays_bit_identical() {
    // The renderer draws last frame's visible discs first: history must change the work only.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let r = render(RenderModel::Disc, 360, 0.1, FlowForm::Physical);
    let mut poses = swarm(&mut rng, Shape::Uniform, 300, 0.1);
    let mut panoramas: Vec<Panorama> = (0..10).map(|_| Panorama::new(&r)).collect();
    let mut plain = Panorama::new(&r);
    for step in 0..30 {
        for p in &mut poses {
            p.x += 0.05 * p.theta.cos() + rng.random_range(-0.02..0.02);
            p.y += 0.05 * p.theta.sin();
            p.theta += rng.random_range(-0.3..0.3);
        }
        // Pairs of agents at exactly the same place (with their own headings and speeds):
        // equal ranges, so the earlier slot must win each pixel, in whatever order drawn.
        for k in (0..poses.len() - 1).step_by(10) {
            (poses[k + 1].x, poses[k + 1].y) = (poses[k].x, poses[k].y);
        }
        if step % 5 == 0 {
            // Slots reordered: last frame's slots now name other agents, and a pair's later
            // slot may be drawn first.
            poses.shuffle(&mut rng);
        }
        let scene = Scene::new(&poses);
        for (viewer, pano) in poses.iter().zip(&mut panoramas) {
            pano.render_in(viewer, &poses, Some(&scene));
            plain.render_plain(viewer, &poses);
            let (a, b): (Vec<_>, Vec<_>) =
                (pano.samples().iter().map(bits).collect(), plain.samples().iter().map(bits).collect());
            assert_eq!(a, b, "step {step} viewer {}", viewer.agent);
        }
    }
}

#[test]
fn the_bounded_point_search_finds_the_stmd_winner_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x9017);
    let (mut sampled, mut all) = (0_u64, 0_u64);
    for &shape in &[Shape::Uniform, Shape::Clusters, Shape::Line, Shape::Piled, Shape::Sparse] {
        for n in [64, 400, 2000] {
            for form in [FlowForm::Physical, FlowForm::Printed] {
                let r = render(RenderModel::Point, 360, 0.0, form);
                let mut poses = swarm(&mut rng, shape, n, 0.1);
                if n == 400 {
                    poses.shuffle(&mut rng);
                    // Equal speeds and spins (the STMR swarm's): the bound is tight.
                    for p in &mut poses {
                        p.v = 0.1;
                        p.omega = 0.3;
                    }
                }
                let scene = Scene::new(&poses);
                let (mut fast, mut plain) = (Panorama::new(&r), Panorama::new(&r));
                for viewer in poses.iter().take(30) {
                    plain.render_plain(viewer, &poses);
                    let want = stmd(plain.samples()).map(bits);
                    let got = fast.peak_in(viewer, &poses, Some(&scene)).map(|s| bits(&s));
                    assert_eq!(got, want, "{shape:?} N={n} {form:?} viewer {}", viewer.agent);
                    assert!(fast.samples().is_empty(), "the bounded search leaves no samples");
                    sampled += u64::from(fast.stats().points_sampled);
                    all += n as u64 - 1;
                }
            }
        }
    }
    assert!(sampled * 3 < all, "the bound skipped too little: {sampled} of {all} points sampled");
}

#[test]
fn non_finite_values_and_small_frames_fall_back_to_the_plain_renderer() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for model in [RenderModel::Disc, RenderModel::Point] {
        let r = render(model, 360, 0.1, FlowForm::Physical);
        let mut poses = swarm(&mut rng, Shape::Uniform, 200, 0.1);
        poses[5].x = f64::NAN;
        poses[9].omega = f64::INFINITY;
        let scene = Scene::new(&poses);
        let (mut fast, mut plain) = (Panorama::new(&r), Panorama::new(&r));
        for viewer in poses.iter().take(12) {
            plain.render_plain(viewer, &poses);
            let want = stmd(plain.samples()).map(bits);
            assert_eq!(
                fast.peak_in(viewer, &poses, Some(&scene)).map(|s| bits(&s)),
                want,
                "{model:?} viewer {}",
                viewer.agent
            );
            assert_eq!(fast.stats().grid_poses, 0, "{model:?}: a frame with NaN must not use the grid");
        }
        // A grid of another slice (or of too few poses) is never used.
        let few = &poses[10..40];
        let other = Scene::new(&poses[..100]);
        fast.render_in(&few[0], few, Some(&other));
        assert_eq!(fast.stats().grid_poses, 0);
    }
}

#[test]
fn a_viewer_outside_the_frame_is_rendered_as_the_plain_renderer_does() {
    // Not one of `others`, and far outside their box: the grid starts from the nearest cell.
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let r = render(RenderModel::Disc, 360, 0.1, FlowForm::Physical);
    let poses = swarm(&mut rng, Shape::Uniform, 300, 0.1);
    for (x, y) in [(-30.0, 5.0), (5.0, 40.0), (100.0, 100.0)] {
        let viewer = Pose { agent: 9999, tick: 0, stamp: 0.0, x, y, theta: 0.3, v: 0.1, omega: 0.2 };
        let (mut fast, mut plain) = (Panorama::new(&r), Panorama::new(&r));
        fast.render_in(&viewer, &poses, Some(&Scene::new(&poses)));
        plain.render_plain(&viewer, &poses);
        let (a, b): (Vec<_>, Vec<_>) =
            (fast.samples().iter().map(bits).collect(), plain.samples().iter().map(bits).collect());
        assert!(!b.is_empty());
        assert_eq!(fast.stats().grid_poses, 300, "the grid was used");
        assert_eq!(a, b, "viewer at ({x}, {y})");
    }
}
