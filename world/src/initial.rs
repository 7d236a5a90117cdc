//! Seeded initial conditions (tick 0): uniform in a square with uniform, aligned or spread
//! headings (within ±s of a common heading), or an explicit list. Every agent starts at the scenario's speed with ω = 0.

use std::f64::consts::PI;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stmr_config::Scenario;
use stmr_config::scenario::{Headings, InitialKind};
use stmr_proto::{Pose, wrap_angle};

/// How many positions an agent draws before it takes the one farthest from the others.
const ATTEMPTS: u32 = 10_000;

/// A position at least `d` from every one `placed`: the first drawn that is, else (a square
/// too full, which the scenario check makes unlikely) the farthest of [`ATTEMPTS`].
fn apart(placed: &[(f64, f64)], d: f64, mut draw: impl FnMut() -> (f64, f64)) -> (f64, f64) {
    let nearest =
        |(x, y): (f64, f64)| placed.iter().map(|&(px, py)| (x - px).hypot(y - py)).fold(f64::INFINITY, f64::min);
    let mut best = (f64::NEG_INFINITY, (0.0, 0.0));
    for _ in 0..ATTEMPTS {
        let p = draw();
        let n = nearest(p);
        if n >= d {
            return p;
        }
        if n > best.0 {
            best = (n, p);
        }
    }
    best.1
}

/// Tick-0 poses of agents 0..N−1, in id order. The same scenario and seed always give the same
/// poses (ChaCha8, drawn agent by agent: x, y, then θ; x and y again while closer than
/// `initial.min_separation` to an agent already placed).
#[must_use]
pub fn initial_poses(scenario: &Scenario, seed: u64) -> Vec<Pose> {
    let i = &scenario.initial;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut placed: Vec<(f64, f64)> = Vec::with_capacity(scenario.agents as usize);
    (0..scenario.agents)
        .map(|agent| {
            let (x, y, theta, v) = match i.kind {
                InitialKind::Square => {
                    let h = 0.5 * i.side;
                    let mut draw = || (i.center_x + rng.random_range(-h..h), i.center_y + rng.random_range(-h..h));
                    let (x, y) = if i.min_separation > 0.0 { apart(&placed, i.min_separation, draw) } else { draw() };
                    placed.push((x, y));
                    let theta = match i.headings {
                        Headings::Uniform => wrap_angle(rng.random_range(-PI..PI)),
                        Headings::Aligned => wrap_angle(i.theta),
                        Headings::Spread => wrap_angle(i.theta + rng.random_range(-i.spread..=i.spread)),
                    };
                    (x, y, theta, scenario.speed)
                }
                InitialKind::Poses => {
                    let p = i.poses[agent as usize];
                    (p.x, p.y, wrap_angle(p.theta), p.v.unwrap_or(scenario.speed))
                }
            };
            Pose { agent, tick: 0, stamp: 0.0, x, y, theta, v, omega: 0.0 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(extra: &str) -> Scenario {
        let text = format!("name = \"i\"\nagents = 400\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n{extra}");
        Scenario::from_toml_str(&text, "i.toml").unwrap()
    }

    #[test]
    fn square_is_seeded_bounded_and_spread() {
        let s = scenario("[initial]\nside = 3.0\ncenter_x = 10.0\n");
        let a = initial_poses(&s, 1);
        assert_eq!(a, initial_poses(&s, 1));
        assert_ne!(a, initial_poses(&s, 2));
        assert!(a.iter().all(|p| (p.x - 10.0).abs() <= 1.5 && p.y.abs() <= 1.5 && p.theta > -PI && p.theta <= PI));
        let mean_x = a.iter().map(|p| p.x).sum::<f64>() / 400.0;
        assert!((mean_x - 10.0).abs() < 0.15, "{mean_x}");
        let left = a.iter().filter(|p| p.theta.cos() < 0.0).count();
        assert!((150..250).contains(&left), "{left}");
        assert!(a.iter().enumerate().all(|(i, p)| p.agent == i as u32 && p.v == 0.1 && p.omega == 0.0));
    }

    #[test]
    fn aligned_and_explicit() {
        let s = scenario("[initial]\nheadings = \"aligned\"\ntheta = 4.0\n");
        assert!(initial_poses(&s, 9).iter().all(|p| p.theta == wrap_angle(4.0)));
        let text = "name = \"e\"\nagents = 2\ndt = 0.05\nduration = 1.0\nspeed = 0.0\n[initial]\nkind = \"poses\"\nposes = [{ x = 1.0, y = 2.0, theta = 0.5 }, { x = -1.0, y = 0.0, theta = 7.0 }]\n";
        let s = Scenario::from_toml_str(text, "e.toml").unwrap();
        let p = initial_poses(&s, 0);
        assert_eq!((p[0].x, p[0].y, p[0].theta), (1.0, 2.0, 0.5));
        assert_eq!(p[1].theta, wrap_angle(7.0));
    }

    #[test]
    fn spread_headings_fill_their_interval_around_the_common_heading() {
        for (theta, spread) in [(0.0, 0.5), (3.0, 1.0), (-2.0, PI)] {
            let s = scenario(&format!("[initial]\nheadings = \"spread\"\ntheta = {theta}\nspread = {spread}\n"));
            let a = initial_poses(&s, 4);
            let off: Vec<f64> = a.iter().map(|p| wrap_angle(p.theta - theta)).collect();
            assert!(off.iter().all(|d| d.abs() <= spread + 1e-12), "θ={theta} s={spread}");
            // Uniform on [−s, s]: mean ≈ 0, variance s²/3 (400 draws: within 15 %).
            let mean = off.iter().sum::<f64>() / 400.0;
            let var = off.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / 400.0;
            assert!(mean.abs() < 0.1 * spread, "mean {mean}");
            assert!((var / (spread * spread / 3.0) - 1.0).abs() < 0.15, "variance {var}");
        }
        let zero = scenario("[initial]\nheadings = \"spread\"\ntheta = 1.0\nspread = 0.0\n");
        assert!(initial_poses(&zero, 1).iter().all(|p| p.theta == 1.0));
    }

    #[test]
    fn a_minimum_separation_is_kept_and_changes_nothing_when_zero() {
        // 400 agents need ≥ 0.1 m apart in a 3 m square: 35 % covered, placed at random.
        let s = scenario("[initial]\nside = 3.0\nmin_separation = 0.1\n");
        let a = initial_poses(&s, 7);
        assert_eq!(a, initial_poses(&s, 7));
        for (i, p) in a.iter().enumerate() {
            for q in &a[..i] {
                assert!((p.x - q.x).hypot(p.y - q.y) >= 0.1, "{p:?} {q:?}");
            }
            assert!(p.x.abs() <= 1.5 && p.y.abs() <= 1.5);
        }
        // Without it, the same draws as a scenario that never heard of it.
        let zero = scenario("[initial]\nside = 3.0\nmin_separation = 0.0\n");
        assert_eq!(initial_poses(&zero, 7), initial_poses(&scenario("[initial]\nside = 3.0\n"), 7));
        let closest = |v: &[Pose]| {
            let mut m = f64::INFINITY;
            for (i, p) in v.iter().enumerate() {
                for q in &v[..i] {
                    m = m.min((p.x - q.x).hypot(p.y - q.y));
                }
            }
            m
        };
        assert!(closest(&initial_poses(&zero, 7)) < 0.1, "the separation is the option's doing");
    }

    #[test]
    fn a_separation_that_cannot_be_kept_is_refused_by_name() {
        let text = "name = \"i\"\nagents = 400\n[initial]\nside = 3.0\nmin_separation = 0.2\n";
        let e = Scenario::from_toml_str(text, "i.toml").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("initial.min_separation"), "{e}");
        let poses = "name = \"i\"\nagents = 2\n[initial]\nkind = \"poses\"\nmin_separation = 0.5\nposes = [{ x = 0.0, y = 0.0, theta = 0.0 }, { x = 0.3, y = 0.0, theta = 0.0 }]\n";
        let e = Scenario::from_toml_str(poses, "i.toml").unwrap_err();
        assert!(e.to_string().contains("agents 0 and 1 start closer"), "{e}");
    }

    #[test]
    fn an_explicit_pose_may_carry_its_own_initial_speed() {
        let text = "name = \"i\"\nagents = 2\nspeed = 0.1\n[initial]\nkind = \"poses\"\nposes = [{ x = 0.0, y = 0.0, theta = 0.0, v = 0.05 }, { x = 1.0, y = 0.0, theta = 0.0 }]\n";
        let s = Scenario::from_toml_str(text, "i.toml").unwrap();
        let p = initial_poses(&s, 1);
        assert_eq!((p[0].v, p[1].v), (0.05, 0.1));
        let fast = text.replace("v = 0.05", "v = 0.5");
        let e = Scenario::from_toml_str(&fast, "i.toml").unwrap_err();
        assert!(e.to_string().contains("outside [0, limits.v_max"), "{e}");
    }
}
