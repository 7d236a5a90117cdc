//! `cucker-smale`: move with the velocity one step of the alignment dynamics
//! v̇ᵢ = (λ/N) Σⱼ ψ(rᵢⱼ)(vⱼ − vᵢ), ψ(r) = K/(σ² + r²)^β, gives, reached exactly by the unicycle;
//! one edge per other agent, of coupling ψ(r) and feedback (λ/N)·ψ(r)·|vⱼ − vᵢ| (m/s², that
//! neighbour's term of v̇ᵢ).

use stmr_config::Scenario;
use stmr_config::scenario::Controller;
use stmr_proto::{AttentionEdge, Pose, wrap_angle};

use super::{ControlLaw, Steer, Tick, edge};

#[derive(Debug, Clone)]
pub struct CuckerSmale {
    gain: f64,
    sigma: f64,
    beta: f64,
    coupling: f64,
}

impl CuckerSmale {
    #[must_use]
    pub fn new(controller: &Controller, _scenario: &Scenario) -> Self {
        let c = controller;
        Self { gain: c.gain(), sigma: c.sigma, beta: c.beta, coupling: c.coupling }
    }
}

impl ControlLaw for CuckerSmale {
    fn decide(&mut self, tick: &mut Tick<'_>) -> Steer {
        let (me, dt) = (tick.me, tick.dt);
        let (u, edges) = cucker_smale(me, &tick.frame.poses, self.gain, self.sigma, self.beta, self.coupling, dt);
        let (v, omega) = reach_velocity(me.theta, u, dt);
        Steer::new(v, omega, edges)
    }
}

/// The velocity vector after one step of v̇ᵢ = (λ/N) Σⱼ ψ(rᵢⱼ)(vⱼ − vᵢ), ψ(r) = K/(σ² + r²)^β,
/// with N the number of agents in the frame; and an edge to every other agent, of coupling ψ and
/// feedback (λ/N)·ψ·|vⱼ − vᵢ|.
#[must_use]
#[allow(clippy::too_many_arguments)]
pub fn cucker_smale(
    me: &Pose,
    others: &[Pose],
    k: f64,
    sigma: f64,
    beta: f64,
    coupling: f64,
    dt: f64,
) -> ((f64, f64), Vec<AttentionEdge>) {
    let vel = |p: &Pose| (p.v * p.theta.cos(), p.v * p.theta.sin());
    let (vx, vy) = vel(me);
    let n = others.len().max(1) as f64;
    let (mut ax, mut ay) = (0.0, 0.0);
    let mut edges = Vec::new();
    for p in others.iter().filter(|p| p.agent != me.agent) {
        let r2 = (p.x - me.x).powi(2) + (p.y - me.y).powi(2);
        let psi = k / (sigma * sigma + r2).powf(beta);
        let (ux, uy) = vel(p);
        ax += psi * (ux - vx);
        ay += psi * (uy - vy);
        edges.push(edge(p.agent, psi, coupling / n * psi * (ux - vx).hypot(uy - vy)));
    }
    let f = coupling / n * dt;
    ((vx + f * ax, vy + f * ay), edges)
}

/// The unicycle command that reaches velocity vector `u` in one step of `dt` from heading
/// `theta`: speed |u| and the turn rate that lands exactly on its direction (no turn when u ≈ 0).
#[must_use]
pub fn reach_velocity(theta: f64, u: (f64, f64), dt: f64) -> (f64, f64) {
    let speed = u.0.hypot(u.1);
    if speed < 1e-12 {
        return (0.0, 0.0);
    }
    (speed, wrap_angle(u.1.atan2(u.0) - theta) / dt)
}
