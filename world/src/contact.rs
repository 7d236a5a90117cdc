//! Bodies that cannot overlap (`[contact]`): discs of one radius, moved apart along the line of
//! their centres after each step, each by half the overlap, headings and commands unchanged (so
//! robots that drive into each other slide along each other), and held inside the arena's walls.

use stmr_config::Scenario;
use stmr_proto::Pose;

/// Passes over all pairs per step: a pair moved apart can push a third into a fourth.
const PASSES: usize = 16;

/// The contact model of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    radius: f64,
    /// Where a centre may be: (x_min, x_max, y_min, y_max).
    walls: Option<(f64, f64, f64, f64)>,
}

impl Contact {
    /// `None` when the scenario has no contact model.
    #[must_use]
    pub fn of(scenario: &Scenario) -> Option<Self> {
        let c = &scenario.contact;
        if !c.enabled {
            return None;
        }
        let radius = scenario.contact_radius();
        let (cx, cy) = (scenario.initial.center_x, scenario.initial.center_y);
        let walls = (c.arena_width > 0.0).then(|| {
            let (hw, hh) = (0.5 * c.arena_width - radius, 0.5 * c.arena_height - radius);
            (cx - hw, cx + hw, cy - hh, cy + hh)
        });
        Some(Self { radius, walls })
    }

    /// Move `poses` (in id order) until no two overlap and none crosses a wall. Deterministic:
    /// pairs in id order, a fixed number of passes at most.
    pub fn resolve(&self, poses: &mut [Pose]) {
        let reach = 2.0 * self.radius;
        for _ in 0..PASSES {
            let mut moved = false;
            for i in 0..poses.len() {
                for j in i + 1..poses.len() {
                    let (dx, dy) = (poses[j].x - poses[i].x, poses[j].y - poses[i].y);
                    let d = dx.hypot(dy);
                    if d >= reach {
                        continue;
                    }
                    // Two centres at one point: apart along x, the lower id to the left.
                    let (ux, uy) = if d > 0.0 { (dx / d, dy / d) } else { (1.0, 0.0) };
                    let half = 0.5 * (reach - d);
                    poses[i].x -= ux * half;
                    poses[i].y -= uy * half;
                    poses[j].x += ux * half;
                    poses[j].y += uy * half;
                    moved = true;
                }
            }
            if let Some((x0, x1, y0, y1)) = self.walls {
                for p in poses.iter_mut() {
                    let (x, y) = (p.x.clamp(x0, x1), p.y.clamp(y0, y1));
                    moved |= (x, y) != (p.x, p.y);
                    (p.x, p.y) = (x, y);
                }
            }
            if !moved {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

    use super::*;
    use crate::World;
    use stmr_proto::VelocityCommand;

    fn scenario(extra: &str) -> Scenario {
        let text = format!(
            "name = \"c\"\nagents = 2\ndt = 0.05\nduration = 20.0\nspeed = 0.2\n\
             [initial]\nkind = \"poses\"\nposes = [{{ x = -1.0, y = 0.0, theta = 0.0 }}, {{ x = 1.0, y = 0.05, theta = 3.141592653589793 }}]\n\
             [render]\nmodel = \"disc\"\nradius = 0.1\n{extra}"
        );
        Scenario::from_toml_str(&text, "c.toml").unwrap()
    }

    fn drive(s: &Scenario, ticks: u64) -> Vec<Vec<Pose>> {
        let mut w = World::new(s, 1);
        let mut all = vec![w.frame().poses.clone()];
        for k in 0..ticks {
            w.step(|agent| Some(VelocityCommand { agent, tick: k, v: 0.2, omega: 0.0 }));
            all.push(w.frame().poses.clone());
        }
        all
    }

    #[test]
    fn two_robots_driving_head_on_never_overlap_and_slide_past_each_other() {
        let with = drive(&scenario("[contact]\nenabled = true"), 300);
        let without = drive(&scenario(""), 300);
        let gap = |p: &[Pose]| (p[0].x - p[1].x).hypot(p[0].y - p[1].y);
        // Without the model they pass through each other; with it never closer than 2ρ.
        assert!(without.iter().map(|p| gap(p)).fold(f64::INFINITY, f64::min) < 0.06);
        assert!(
            with.iter().all(|p| gap(p) >= 0.2 - 1e-12),
            "closest {}",
            with.iter().map(|p| gap(p)).fold(f64::INFINITY, f64::min)
        );
        // They met, slid along each other (off their lines) and went on: each ends past the other.
        let last = with.last().unwrap();
        assert!(with.iter().any(|p| gap(p) < 0.2 + 1e-9), "they never touched");
        assert!(last[0].x > 1.0 && last[1].x < -1.0, "{last:?}");
        assert!(last[0].y < 0.0 && last[1].y > 0.05, "pushed apart sideways: {last:?}");
        // Headings and recorded commands are theirs: contact only moves centres.
        assert!(last.iter().all(|p| p.v == 0.2 && p.omega == 0.0));
        assert_eq!((last[0].theta, last[1].theta), (0.0, without.last().unwrap()[1].theta));
        // The correction is symmetric: the pair's midpoint moves as without contact.
        for (a, b) in with.iter().zip(&without) {
            let mid = |p: &[Pose]| (0.5 * (p[0].x + p[1].x), 0.5 * (p[0].y + p[1].y));
            let (m, n) = (mid(a), mid(b));
            assert!((m.0 - n.0).abs() < 1e-12 && (m.1 - n.1).abs() < 1e-12);
        }
    }

    #[test]
    fn walls_hold_a_robot_inside_the_arena() {
        let s = scenario("[contact]\nenabled = true\narena_width = 1.0\narena_height = 0.6");
        // The poses start outside the 1 × 0.6 m arena: held inside from the first step.
        for p in drive(&s, 200).iter().skip(1).flatten() {
            assert!(p.x.abs() <= 0.4 + 1e-12 && p.y.abs() <= 0.2 + 1e-12, "{p:?}");
        }
    }

    #[test]
    fn robots_that_never_touch_move_bit_for_bit_as_without_contact() {
        let parallel = "[initial]\nkind = \"poses\"\nposes = [{ x = 0.0, y = 0.0, theta = 0.0 }, { x = 0.0, y = 0.5, theta = 0.0 }]\n";
        let s = |extra: &str| {
            let text = format!(
                "name = \"c\"\nagents = 2\ndt = 0.05\nduration = 5.0\nspeed = 0.2\n{parallel}[render]\nmodel = \"disc\"\nradius = 0.1\n{extra}"
            );
            Scenario::from_toml_str(&text, "c.toml").unwrap()
        };
        assert!(Contact::of(&s("")).is_none());
        assert_eq!(drive(&s("[contact]\nenabled = true"), 100), drive(&s(""), 100));
    }
}
