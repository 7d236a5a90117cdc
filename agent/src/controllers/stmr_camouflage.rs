//! `stmr-camouflage`: motion camouflage of the tracked target (Justh & Krishnaprasad 2006): null
//! the line-of-sight rotation, ω = K_mc·λ̇ with λ̇ = Q̇ + θ̇ₐ, Q̇ the flow of the target's centre
//! (not of its strongest pixel, which sits at an edge and carries the target's spin).

use super::stmr::{TargetLaw, TargetView};

#[derive(Debug, Clone, Copy, Default)]
pub struct Camouflage;

impl TargetLaw for Camouflage {
    fn turn_rate(&self, gain: f64, target: TargetView, own_omega: f64) -> f64 {
        gain * (target.los_flow + own_omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camouflage_removes_own_rotation() {
        // Flow −0.3 while turning at 0.5: the line of sight rotates at +0.2.
        let t = TargetView { gamma: 1.0, flow: 9.0, los_flow: -0.3 };
        let w = Camouflage.turn_rate(2.0, t, 0.5);
        assert!((w - 0.4).abs() < 1e-15);
    }

    /// Two agents, the target spinning fast: ω = K_mc·λ̇, with λ̇ the closed form
    /// (v_b sin(θ_b − λ) − v_a sin(θ_a − λ)) / r, to rounding; the spin takes no part.
    #[test]
    fn camouflage_turns_on_the_closed_form_line_of_sight_rate_whatever_the_target_spins() {
        use crate::Agent;
        use crate::controllers::tests::scenario;
        use stmr_proto::{Pose, PoseFrame};

        let (gain, va, vb) = (10.0, 0.1, 0.1);
        for (xb, yb, theta_a, theta_b, omega_a, omega_b) in
            [(1.2, 0.4, 0.3, 2.0, 0.0, 2.5), (0.6, -0.9, -1.0, 0.2, 0.4, -3.0), (-1.5, 0.2, 2.9, -2.0, -0.2, 1.0)]
        {
            let pose = |agent, x, y, theta, v, omega| Pose { agent, tick: 0, stamp: 0.0, x, y, theta, v, omega };
            let frame = PoseFrame {
                tick: 0,
                stamp: 0.0,
                poses: vec![pose(0, 0.0, 0.0, theta_a, va, omega_a), pose(1, xb, yb, theta_b, vb, omega_b)],
            };
            let s = scenario(2, "stmr-camouflage", &format!("gain = {gain}\n[dwell]\nenabled = false"));
            let mut a = Agent::new(0, &s);
            let d = a.decide(&frame).unwrap();
            assert_eq!(d.attention.stmd.unwrap().target, Some(1));
            let (r, lambda) = (f64::hypot(xb, yb), yb.atan2(xb));
            let rate = (vb * (theta_b - lambda).sin() - va * (theta_a - lambda).sin()) / r;
            let want = (gain * rate).clamp(-s.limits.omega_max, s.limits.omega_max);
            assert!((d.command.omega - want).abs() < 1e-12, "ω {} want {want} (spin {omega_b})", d.command.omega);
        }
    }
}
