//! Unicycle kinematics (paper Eq. 5): ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω, integrated exactly over a
//! step for constant (v, ω).

use stmr_proto::wrap_angle;

/// sin(x)/x, accurate near 0.
#[must_use]
pub fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        let x2 = x * x;
        1.0 - x2 / 6.0 + x2 * x2 / 120.0
    } else {
        x.sin() / x
    }
}

/// Position and heading after moving with (v, ω) for `dt`: the exact circular arc, which becomes
/// the straight line as ω → 0 (the chord form x' = x + v·dt·sinc(ω dt/2)·cos(θ + ω dt/2) has no
/// division by ω, so it is exact and smooth for every ω). The heading is wrapped to (−π, π].
#[must_use]
pub fn integrate(x: f64, y: f64, theta: f64, v: f64, omega: f64, dt: f64) -> (f64, f64, f64) {
    let half = 0.5 * omega * dt;
    let chord = v * dt * sinc(half);
    let mid = theta + half;
    (x + chord * mid.cos(), y + chord * mid.sin(), wrap_angle(theta + omega * dt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn arc_matches_the_closed_form_circle() {
        // Start at the origin heading +x, turning left: centre of the circle at (0, R), R = v/ω.
        for &(v, omega, dt) in &[(0.1, 0.5, 0.05), (0.22, 2.84, 0.3), (0.1, -1.0, 1.0), (0.05, 0.3, 7.0)] {
            let (x, y, th) = integrate(0.0, 0.0, 0.0, v, omega, dt);
            let r = v / omega;
            let phi = omega * dt;
            assert!((x - r * phi.sin()).abs() < 1e-14, "{x}");
            assert!((y - r * (1.0 - phi.cos())).abs() < 1e-14, "{y}");
            assert!((th - wrap_angle(phi)).abs() < 1e-14);
        }
    }

    #[test]
    fn small_turn_rates_tend_to_the_straight_line_smoothly() {
        let (v, dt, theta) = (0.1, 0.05, 0.7_f64);
        let straight = (v * dt * theta.cos(), v * dt * theta.sin());
        let (x, y, th) = integrate(0.0, 0.0, theta, v, 0.0, dt);
        assert_eq!((x, y, th), (straight.0, straight.1, theta));
        // Continuity across the series switch-over (|ω dt/2| = 1e-4, ω = 4e-3 here), against
        // the division form where it is well conditioned and its Taylor series where it is not.
        for &omega in &[1e-9, 1e-6, 3.9e-3, 4.1e-3, 1e-2, 0.3] {
            let (x, y, _) = integrate(0.0, 0.0, theta, v, omega, dt);
            let (ex, ey) = if omega < 1e-5 {
                let h = 0.5 * omega * dt;
                (v * dt * (theta.cos() - h * theta.sin()), v * dt * (theta.sin() + h * theta.cos()))
            } else {
                let r = v / omega;
                (r * ((theta + omega * dt).sin() - theta.sin()), -r * ((theta + omega * dt).cos() - theta.cos()))
            };
            assert!((x - ex).abs() < 1e-13 && (y - ey).abs() < 1e-13, "ω = {omega}: {x} {ex} {y} {ey}");
        }
    }

    #[test]
    fn composing_steps_equals_one_long_step() {
        let (mut x, mut y, mut th) = (1.0, -2.0, 3.0);
        for _ in 0..100 {
            (x, y, th) = integrate(x, y, th, 0.1, 0.4, 0.05);
        }
        let (x1, y1, th1) = integrate(1.0, -2.0, 3.0, 0.1, 0.4, 5.0);
        assert!((x - x1).abs() < 1e-12 && (y - y1).abs() < 1e-12 && wrap_angle(th - th1).abs() < 1e-12);
        assert!(th > -PI && th <= PI);
    }
}
