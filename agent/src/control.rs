//! Control laws: from what the STMD tracks to a saturated velocity command.

use stmr_proto::scenario::{ControllerKind, Limits};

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
    }
}

/// Saturate a command at the robot limits. NaN becomes 0 (stop), so a command is always finite.
#[must_use]
pub fn saturate(limits: &Limits, v: f64, omega: f64) -> (f64, f64) {
    let clamp = |x: f64, m: f64| if x.is_nan() { 0.0 } else { x.clamp(-m, m) };
    (clamp(v, limits.v_max), clamp(omega, limits.omega_max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pursuit_turns_towards_the_target_and_saturates() {
        let lim = Limits::default();
        let left = TargetView { gamma: 0.5, flow: 0.0 };
        assert_eq!(turn_rate(ControllerKind::StmrPursuit, 0.1, Some(left), 0.0), 0.05);
        assert_eq!(turn_rate(ControllerKind::StmrPursuit, 0.1, None, 0.3), 0.0);
        assert_eq!(saturate(&lim, 1.0, -10.0), (0.22, -2.84));
        assert_eq!(saturate(&lim, f64::NAN, f64::NAN), (0.0, 0.0));
        assert_eq!(saturate(&lim, -0.1, 0.2), (-0.1, 0.2));
    }

    #[test]
    fn camouflage_removes_own_rotation() {
        // Flow −0.3 while turning at 0.5: the line of sight rotates at +0.2.
        let t = TargetView { gamma: 1.0, flow: -0.3 };
        let w = turn_rate(ControllerKind::StmrCamouflage, 2.0, Some(t), 0.5);
        assert!((w - 0.4).abs() < 1e-15);
    }
}
