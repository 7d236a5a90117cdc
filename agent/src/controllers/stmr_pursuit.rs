//! `stmr-pursuit`: pure pursuit of the tracked target (paper Eq. 4), ω = K·γ.

use super::stmr::{TargetLaw, TargetView};

#[derive(Debug, Clone, Copy, Default)]
pub struct Pursuit;

impl TargetLaw for Pursuit {
    fn turn_rate(&self, gain: f64, target: TargetView, _own_omega: f64) -> f64 {
        gain * target.gamma
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pursuit_turns_towards_the_target() {
        let left = TargetView { gamma: 0.5, flow: 0.0, los_flow: 0.0 };
        assert_eq!(Pursuit.turn_rate(0.1, left, 0.0), 0.05);
        assert_eq!(Pursuit.turn_rate(0.1, left, 0.3), 0.05);
    }
}
