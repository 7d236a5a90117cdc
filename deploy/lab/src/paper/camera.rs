//! Camera perception in the suite: how often the STMD on flow measured from rendered images
//! picks the neighbour the analytic STMD picks (on the frames of Fig. sim1a's first initial
//! condition, against resolution and sensor noise), and the flow signal of both over one agent's
//! panorama and over time (on the first camera Turtlebot trial).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use stmr_agent::perception::camera::{Eye, StmdAgreement};
use stmr_agent::perception::{Panorama, pixel_of, stmd};
use stmr_monitor::plot::{LinePlot, Panel, PlotError, Series, grid_plot};
use stmr_proto::PoseFrame;

use super::{RunData, Runs};

/// One cell of the agreement table.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub pixels: u32,
    pub noise: f64,
    /// Agent-frames compared, and the share that picked the same neighbour.
    pub compared: u64,
    pub agreed: f64,
}

/// Resolutions and noise levels of the table (the robots': 640 pixels, σ = 0.01).
#[must_use]
pub fn grid(quick: bool) -> (Vec<u32>, Vec<f64>) {
    if quick { (vec![90, 640], vec![0.01]) } else { (vec![90, 180, 360, 640, 1440], vec![0.0, 0.01, 0.03]) }
}

/// Seconds of the run compared (the first ones).
#[must_use]
pub fn seconds(quick: bool) -> f64 {
    if quick { 2.0 } else { 10.0 }
}

fn frames(run: &RunData, seconds: f64) -> Vec<PoseFrame> {
    let dt = run.scenario.dt;
    run.poses
        .iter()
        .enumerate()
        .take_while(|(k, _)| (*k as f64) * dt < seconds - 1e-9)
        .map(|(k, poses)| PoseFrame { tick: k as u64, stamp: k as f64 * dt, poses: poses.clone() })
        .collect()
}

/// The agreement over the grid, on the first Fig. sim1a run's frames.
#[must_use]
pub fn agreement(runs: &Runs) -> Vec<Cell> {
    let Some(run) = runs.dwell.first() else { return Vec::new() };
    let quick = runs.suite.quick;
    let frames = frames(run, seconds(quick));
    let (pixels, noises) = grid(quick);
    let mut out = Vec::new();
    for &noise in &noises {
        for &p in &pixels {
            let mut s = run.scenario.clone();
            s.camera.pixels = p;
            s.camera.noise = noise;
            let mut a = StmdAgreement::new(&s);
            for f in &frames {
                a.observe(f);
            }
            out.push(Cell { pixels: p, noise, compared: a.compared, agreed: a.fraction() });
        }
    }
    out
}

/// The section of `claims.md` and `paper.md`.
#[must_use]
pub fn markdown(cells: &[Cell], quick: bool, figure: &str) -> String {
    let mut md = String::from("\n## Camera perception\n\n");
    md.push_str(
        "With `render.flow = \"image\"` each agent renders a grayscale panoramic line (walls at infinity with a faint seeded texture, every robot a striped disc of ρ = 0.10 m darker than the walls, pixel-area antialiasing, blur σ = 1 pixel, sensor noise) and measures optic flow between consecutive frames with a 1-D Farnebäck (polynomial expansion, the robots' `opencv_apps` settings: 3 levels, window 15, 3 iterations, poly_n 5, σ 1.2). The STMD takes max / argmax of |flow| over the pixels that image a neighbour.\n\n",
    );
    let (pixels, noises) = grid(quick);
    let _ = writeln!(
        md,
        "How often it picks the neighbour the analytic STMD (physical flow, the same discs at the same pixels) picks, over every agent and frame of the first {} s of Fig. sim1a's first initial condition (20 agents):\n",
        seconds(quick)
    );
    md.push_str("| noise σ \\ pixels P |");
    for p in &pixels {
        let _ = write!(md, " {p} |");
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(pixels.len()));
    md.push('\n');
    for &noise in &noises {
        let _ = write!(md, "| {noise} |");
        for &p in &pixels {
            match cells.iter().find(|c| c.pixels == p && c.noise == noise) {
                Some(c) => {
                    let _ = write!(md, " {:.1} % |", 100.0 * c.agreed);
                }
                None => md.push_str(" – |"),
            }
        }
        md.push('\n');
    }
    let _ = writeln!(md, "\n![camera flow]({figure})\n");
    md
}

/// Analytic and measured flow of agent 0 of `run` (a camera run), replayed from its poses: the
/// ring at time `at`, and the STMD's peak |flow| over time.
struct Replay {
    azimuths: Vec<f64>,
    analytic_ring: Vec<f64>,
    measured_ring: Vec<f64>,
    /// The measured ring on the pixels that image a neighbour (the STMD's candidates), `NaN`
    /// elsewhere.
    candidates: Vec<f64>,
    /// (t, analytic peak |flow|, measured peak |flow|)
    peaks: Vec<(f64, f64, f64)>,
}

fn replay(run: &RunData, at: f64) -> Option<Replay> {
    let s = &run.scenario;
    let mut eye = Eye::new(0, s)?;
    let mut geometry = s.render.clone();
    geometry.pixels = s.camera.pixels;
    // The geometric render carries the physical flow until the camera writes its measurement
    // over it: the analytic values are read in between.
    let mut seen = Panorama::new(&geometry);
    let mut out = Replay {
        azimuths: seen.azimuths().to_vec(),
        analytic_ring: Vec::new(),
        measured_ring: Vec::new(),
        candidates: Vec::new(),
        peaks: Vec::new(),
    };
    for (k, poses) in run.poses.iter().enumerate() {
        let me = poses.iter().find(|p| p.agent == 0)?;
        if !eye.due(k as u64) {
            continue;
        }
        let t = k as f64 * s.dt;
        let peak = |p: &Panorama| stmd(p.samples()).map_or(f64::NAN, |x| x.flow.abs());
        seen.render(me, poses);
        let analytic_peak = peak(&seen);
        let take_ring = out.analytic_ring.is_empty() && t >= at - 1e-9;
        let analytic_ring = if take_ring { seen.ring_flow().to_vec() } else { Vec::new() };
        eye.capture(k as u64, me, poses, &mut seen);
        if eye.measured().is_empty() {
            continue;
        }
        out.peaks.push((t, analytic_peak, peak(&seen)));
        if take_ring {
            out.analytic_ring = analytic_ring;
            out.measured_ring = eye.measured().to_vec();
            out.candidates = vec![f64::NAN; out.measured_ring.len()];
            for x in seen.samples() {
                out.candidates[pixel_of(x.gamma, out.measured_ring.len())] = x.flow;
            }
        }
    }
    Some(out)
}

/// `dir/camera-flow.png|svg`: the flow over agent 0's panorama at t = 5 s and its STMD's peak
/// over time, analytic and measured, in the first camera pursuit trial.
pub fn figure(runs: &Runs, dir: &Path) -> Result<Option<PathBuf>, PlotError> {
    let Some(run) = runs.pursuit_camera.first() else { return Ok(None) };
    let Some(r) = replay(run, 5.0) else { return Ok(None) };
    let series = |label: &str, x: &[f64], y: &[f64]| Series {
        label: label.to_owned(),
        points: x.iter().copied().zip(y.iter().copied()).collect(),
    };
    let ring = LinePlot {
        title: "flow over the panorama of agent 0 at t = 5 s".to_owned(),
        x_label: "azimuth γ (rad, 0 ahead)".to_owned(),
        y_label: "optic flow (rad/s)".to_owned(),
        series: vec![
            series("analytic (physical)", &r.azimuths, &r.analytic_ring),
            series("measured (Farnebäck on the image)", &r.azimuths, &r.measured_ring),
            series("measured, on the pixels that image a neighbour", &r.azimuths, &r.candidates),
        ],
    };
    let t: Vec<f64> = r.peaks.iter().map(|p| p.0).collect();
    let over_time = LinePlot {
        title: "STMD peak |flow| of agent 0".to_owned(),
        x_label: "time (s)".to_owned(),
        y_label: "max |flow| (rad/s)".to_owned(),
        series: vec![
            series("analytic", &t, &r.peaks.iter().map(|p| p.1).collect::<Vec<_>>()),
            series("measured", &t, &r.peaks.iter().map(|p| p.2).collect::<Vec<_>>()),
        ],
    };
    let p = dir.join("camera-flow");
    grid_plot(
        "Camera perception — analytic vs measured optic flow (Turtlebot pursuit, camera trial 1)",
        &[Panel::Line(ring), Panel::Line(over_time)],
        2,
        &p.with_extension("png"),
        &p.with_extension("svg"),
    )?;
    Ok(Some(p.with_extension("png")))
}
