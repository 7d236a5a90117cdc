//! The 1-D Farnebäck of `render.flow = "image"` against OpenCV's own
//! `cv2.calcOpticalFlowFarneback` (what the paper's robots ran, through `opencv_apps`) on the
//! same rendered camera lines: a turning viewer, a crossing neighbour, and the 20 agents of the
//! paper's set-up seen by three of them. OpenCV comes from `opencv-python-headless`, pinned in
//! `tests/python/requirements-opencv.txt` and installed by the harness into `target/pyenv-opencv/`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::io::Write as _;
use std::process::{Command, Stdio};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use stmr_agent::perception::camera::{LineCamera, Look, Texture};
use stmr_agent::perception::farneback::{FarnebackParams, farneback};
use stmr_proto::Pose;
use stmr_tests::python_env;
use stmr_world::kinematics::integrate;

fn pose(agent: u32, x: f64, y: f64, theta: f64, v: f64, omega: f64) -> Pose {
    Pose { agent, tick: 0, stamp: 0.0, x, y, theta, v, omega }
}

/// Every pose `dt` later, moved as the world moves it.
fn later(poses: &[Pose], dt: f64) -> Vec<Pose> {
    poses
        .iter()
        .map(|p| {
            let (x, y, theta) = integrate(p.x, p.y, p.theta, p.v, p.omega, dt);
            Pose { x, y, theta, ..*p }
        })
        .collect()
}

/// 8-bit levels, as a camera and OpenCV have them.
fn quantised(line: &[f64]) -> Vec<f64> {
    line.iter().map(|x| (x.clamp(0.0, 1.0) * 255.0).round() / 255.0).collect()
}

/// (prev, next) lines of each scene, seen by `viewers` of it.
fn scenes() -> Vec<(String, Vec<f64>, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cam = LineCamera {
        pixels: 640,
        oversample: 4,
        radius: 0.1,
        walls: Texture::seeded(0.8, 0.12, 6, 24, &mut rng),
        blur: 1.0,
        noise: 0.0,
    };
    let look = |_| Look { level: 0.3, stripes: 0.1, cycles: 6.0 };
    let dt = 0.05;
    let mut quiet = ChaCha8Rng::seed_from_u64(0);
    let mut out = Vec::new();
    let mut shot = |label: String, at: &[Pose], viewer: usize| {
        let next = later(at, dt);
        let a = quantised(&cam.render(&at[viewer], at, look, &mut quiet));
        let b = quantised(&cam.render(&next[viewer], &next, look, &mut quiet));
        out.push((label, a, b));
    };
    shot(
        "turning viewer".into(),
        &[pose(0, 0.0, 0.0, 0.2, 0.0, 0.6), pose(1, 1.0, 0.4, 2.0, 0.0, 0.0), pose(2, -0.7, -0.9, 0.0, 0.0, 0.0)],
        0,
    );
    shot("crossing neighbour".into(), &[pose(0, 0.0, 0.0, 0.0, 0.1, 0.0), pose(1, 0.8, 0.0, 1.6, 0.2, 0.3)], 0);
    // The paper's density: 20 agents in a 3 m square, at 0.1 m/s, turning up to 0.3 rad/s.
    let swarm: Vec<Pose> = (0..20)
        .map(|i| {
            let (x, y) = (rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5));
            pose(i, x, y, rng.random_range(-3.1..3.1), 0.1, rng.random_range(-0.3..0.3))
        })
        .collect();
    for viewer in [0, 7, 13] {
        shot(format!("20 agents, viewer {viewer}"), &swarm, viewer);
    }
    out
}

#[test]
fn the_rust_farneback_measures_what_opencv_measures_on_the_same_lines() {
    let params = FarnebackParams::default();
    let scenes = scenes();
    let job = json!({
        "pairs": scenes.iter().map(|(_, a, b)| json!([a, b])).collect::<Vec<_>>(),
        "levels": params.levels,
        "window": params.window,
        "iterations": params.iterations,
        "poly_n": params.poly_n,
        "poly_sigma": params.poly_sigma,
    });
    let python = python_env("requirements-opencv.txt", "pyenv-opencv");
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("python/farneback_cv.py");
    let mut child = Command::new(python)
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(job.to_string().as_bytes()).unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "OpenCV's side failed: {}", String::from_utf8_lossy(&o.stderr));
    let answer: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(answer["opencv"].as_str().unwrap().starts_with("4."), "{}", answer["opencv"]);
    for ((label, a, b), cv) in scenes.iter().zip(answer["flows"].as_array().unwrap()) {
        let cv: Vec<f64> = cv.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let ours = farneback(a, b, params);
        assert_eq!(cv.len(), ours.len(), "{label}");
        let mut diffs: Vec<f64> =
            ours.iter().zip(&cv).filter(|(o, _)| o.is_finite()).map(|(o, c)| (o - c).abs()).collect();
        assert!(diffs.len() as f64 >= 0.95 * ours.len() as f64, "{label}: {} pixels measured", diffs.len());
        diffs.sort_by(f64::total_cmp);
        let at = |q: f64| diffs[((diffs.len() - 1) as f64 * q) as usize];
        let spread = cv.iter().map(|c| c.abs()).fold(0.0, f64::max);
        eprintln!(
            "{label}: |ours − OpenCV| median {:.4}, 90 % {:.4}, max {:.4} px/frame; OpenCV's largest |flow| {spread:.3}",
            at(0.5),
            at(0.9),
            at(1.0)
        );
        if label == "turning viewer" {
            // Everything flows at −θ̇·P/(2π)/fps: both methods are near it (which also shows the
            // harness hands OpenCV a problem it can solve).
            let truth = -0.6 * 640.0 / std::f64::consts::TAU * 0.05;
            let median_error = |v: &[f64]| {
                let mut e: Vec<f64> = v.iter().filter(|x| x.is_finite()).map(|x| (x - truth).abs()).collect();
                e.sort_by(f64::total_cmp);
                e[e.len() / 2]
            };
            let (mine, theirs) = (median_error(&ours), median_error(&cv));
            eprintln!("turning viewer: median error against {truth:.3} px/frame: ours {mine:.4}, OpenCV {theirs:.4}");
            assert!(mine < 0.1 && theirs < 0.15, "median errors: ours {mine}, OpenCV {theirs}");
        }
        assert!(at(0.5) < 0.08, "{label}: median difference {} px/frame", at(0.5));
        assert!(at(0.9) < 0.15, "{label}: 90th percentile {} px/frame", at(0.9));
        assert!(at(1.0) < 0.5, "{label}: largest difference {} px/frame", at(1.0));
    }
}
