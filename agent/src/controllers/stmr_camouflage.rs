//! `stmr-camouflage`: motion camouflage of the tracked target (Justh & Krishnaprasad 2006): null
//! the line-of-sight rotation, ω = K_mc·λ̇ with λ̇ = Q̇ + θ̇ₐ the derotated flow at the target.

use super::stmr::{TargetLaw, TargetView};

#[derive(Debug, Clone, Copy, Default)]
pub struct Camouflage;

impl TargetLaw for Camouflage {
    fn turn_rate(&self, gain: f64, target: TargetView, own_omega: f64) -> f64 {
        gain * (target.flow + own_omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camouflage_removes_own_rotation() {
        // Flow −0.3 while turning at 0.5: the line of sight rotates at +0.2.
        let t = TargetView { gamma: 1.0, flow: -0.3 };
        let w = Camouflage.turn_rate(2.0, t, 0.5);
        assert!((w - 0.4).abs() < 1e-15);
    }
}
