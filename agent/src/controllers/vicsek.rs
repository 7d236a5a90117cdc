//! `vicsek`: turn towards the (optionally noisy) circular mean heading of the neighbours within
//! R, self included, ω = K_v·wrap(θ̄ + noise − θ); one attention edge per such neighbour, of
//! coupling 1 and feedback K_v·|wrap(θⱼ − θ)| / |Nᵢ| (|Nᵢ| the agents averaged, self included):
//! neighbour j's share of ω when the headings are close, θ̄ − θ ≈ Σⱼ wrap(θⱼ − θ) / |Nᵢ|.

use rand::RngExt;
use stmr_config::Scenario;
use stmr_config::scenario::Controller;
use stmr_proto::{AgentId, Pose, wrap_angle};

use super::{ControlLaw, Steer, Tick, edge};

#[derive(Debug, Clone)]
pub struct Vicsek {
    gain: f64,
    radius: f64,
    /// η: the mean heading is perturbed by U(−η/2, η/2) from the tick's noise stream.
    noise: f64,
    speed: f64,
}

impl Vicsek {
    #[must_use]
    pub fn new(controller: &Controller, scenario: &Scenario) -> Self {
        let c = controller;
        Self { gain: c.gain(), radius: c.radius, noise: c.noise, speed: scenario.speed }
    }
}

impl ControlLaw for Vicsek {
    fn decide(&mut self, tick: &mut Tick<'_>) -> Steer {
        let me = tick.me;
        let (mut mean, within) = vicsek_mean(me, &tick.frame.poses, self.radius);
        let eta = self.noise;
        if eta > 0.0 {
            mean += tick.rng.random_range(-0.5 * eta..0.5 * eta);
        }
        let omega = self.gain * wrap_angle(mean - me.theta);
        let share = self.gain / (within.len() + 1) as f64;
        let edges = within.iter().map(|&(j, theta)| edge(j, 1.0, share * wrap_angle(theta - me.theta))).collect();
        Steer::new(self.speed, omega, edges)
    }
}

/// The circular mean heading θ̄ of the neighbours within `radius` and of the agent itself, and
/// those neighbours with their headings, in frame order.
#[must_use]
pub fn vicsek_mean(me: &Pose, others: &[Pose], radius: f64) -> (f64, Vec<(AgentId, f64)>) {
    let (mut s, mut c) = (me.theta.sin(), me.theta.cos());
    let mut within = Vec::new();
    for p in others.iter().filter(|p| p.agent != me.agent) {
        if (p.x - me.x).hypot(p.y - me.y) <= radius {
            s += p.theta.sin();
            c += p.theta.cos();
            within.push((p.agent, p.theta));
        }
    }
    (s.atan2(c), within)
}
