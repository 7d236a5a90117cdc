//! Control laws: from what the STMD tracks (or, for the classic models, from the neighbours'
//! poses or the whole flow ring) to a velocity command, before saturation.

use stmr_config::scenario::ControllerKind;
use stmr_proto::{AgentId, Pose, wrap_angle};

/// What the agent knows of its tracked target this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetView {
    /// Body azimuth γ of the target (rad).
    pub gamma: f64,
    /// Optic flow at the target (rad/s).
    pub flow: f64,
}

/// Turn-rate law of the STMR controllers, given the viewer's own turn rate `own_omega` (the
/// rotational flow component it removes to get the line-of-sight rate).
#[must_use]
pub fn turn_rate(kind: ControllerKind, gain: f64, target: Option<TargetView>, own_omega: f64) -> f64 {
    let Some(t) = target else { return 0.0 };
    match kind {
        // Pure pursuit (paper Eq. 4): ω = K·γ.
        ControllerKind::StmrPursuit => gain * t.gamma,
        // Motion camouflage (Justh & Krishnaprasad 2006): null the line-of-sight rotation,
        // ω = K_mc·λ̇ with λ̇ = Q̇ + θ̇_a the derotated flow at the target.
        ControllerKind::StmrCamouflage => gain * (t.flow + own_omega),
        // The other kinds do not steer by a single target.
        _ => 0.0,
    }
}

/// Vicsek: the circular mean heading θ̄ of the neighbours within `radius` and of the agent
/// itself, and those neighbours. ω = K_v·wrap(θ̄ + noise − θ) is left to the caller.
#[must_use]
pub fn vicsek_mean(me: &Pose, others: &[Pose], radius: f64) -> (f64, Vec<AgentId>) {
    let (mut s, mut c) = (me.theta.sin(), me.theta.cos());
    let mut within = Vec::new();
    for p in others.iter().filter(|p| p.agent != me.agent) {
        if (p.x - me.x).hypot(p.y - me.y) <= radius {
            s += p.theta.sin();
            c += p.theta.cos();
            within.push(p.agent);
        }
    }
    (s.atan2(c), within)
}

/// Cucker–Smale: the velocity vector after one step of v̇ᵢ = (λ/N) Σⱼ ψ(rᵢⱼ)(vⱼ − vᵢ),
/// ψ(r) = K/(σ² + r²)^β, with N the number of agents in the frame; and ψ for every other agent.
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
) -> ((f64, f64), Vec<(AgentId, f64)>) {
    let vel = |p: &Pose| (p.v * p.theta.cos(), p.v * p.theta.sin());
    let (vx, vy) = vel(me);
    let n = others.len().max(1) as f64;
    let (mut ax, mut ay) = (0.0, 0.0);
    let mut weights = Vec::new();
    for p in others.iter().filter(|p| p.agent != me.agent) {
        let r2 = (p.x - me.x).powi(2) + (p.y - me.y).powi(2);
        let psi = k / (sigma * sigma + r2).powf(beta);
        let (ux, uy) = vel(p);
        ax += psi * (ux - vx);
        ay += psi * (uy - vy);
        weights.push((p.agent, psi));
    }
    let f = coupling / n * dt;
    ((vx + f * ax, vy + f * ay), weights)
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

/// MA-WFI's first cosine harmonic of the flow ring, a₁ = (Δγ/π) Σₖ Q̇ₖ cos γₖ, given as the
/// ring's (azimuth, flow) pairs.
#[must_use]
pub fn wfi_a1(azimuths: &[f64], flows: &[f64]) -> f64 {
    let dgamma = std::f64::consts::TAU / azimuths.len().max(1) as f64;
    azimuths.iter().zip(flows).map(|(g, q)| q * g.cos()).sum::<f64>() * dgamma / std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pursuit_turns_towards_the_target() {
        let left = TargetView { gamma: 0.5, flow: 0.0 };
        assert_eq!(turn_rate(ControllerKind::StmrPursuit, 0.1, Some(left), 0.0), 0.05);
        assert_eq!(turn_rate(ControllerKind::StmrPursuit, 0.1, None, 0.3), 0.0);
    }

    #[test]
    fn camouflage_removes_own_rotation() {
        // Flow −0.3 while turning at 0.5: the line of sight rotates at +0.2.
        let t = TargetView { gamma: 1.0, flow: -0.3 };
        let w = turn_rate(ControllerKind::StmrCamouflage, 2.0, Some(t), 0.5);
        assert!((w - 0.4).abs() < 1e-15);
    }
}
