//! The world: unicycle kinematics, seeded initial conditions, and the step that applies every
//! agent's command. No I/O; the `stmr-world` process and the in-process simulator share it.

pub mod contact;
pub mod fake_robot;
pub mod initial;
pub mod kinematics;
pub mod odometry;
#[cfg(feature = "runtime")]
pub mod runtime;

use stmr_config::Scenario;
use stmr_config::scenario::Limits;
use stmr_proto::{AgentId, Pose, PoseFrame, VelocityCommand};

/// The simulated world's state: the poses of tick `tick`.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    dt: f64,
    limits: Limits,
    contact: Option<contact::Contact>,
    frame: PoseFrame,
}

impl World {
    /// Tick 0 of `scenario` with initial conditions drawn from `seed`.
    #[must_use]
    pub fn new(scenario: &Scenario, seed: u64) -> Self {
        let poses = initial::initial_poses(scenario, seed);
        Self {
            dt: scenario.dt,
            limits: scenario.limits.clone(),
            contact: contact::Contact::of(scenario),
            frame: PoseFrame { tick: 0, stamp: 0.0, poses },
        }
    }

    /// The current frame (tick k's raw poses).
    #[must_use]
    pub fn frame(&self) -> &PoseFrame {
        &self.frame
    }

    /// Simulated time of tick `tick` (s): `tick · dt`, computed the same way everywhere.
    #[must_use]
    pub fn time_of(&self, tick: u64) -> f64 {
        tick as f64 * self.dt
    }

    /// Apply the tick-k commands over dt and move to tick k + 1. `command(agent)` gives the
    /// command of each agent (None: it stops). Commands are saturated at the limits; each new
    /// pose carries the (v, ω) actually applied.
    pub fn step(&mut self, mut command: impl FnMut(AgentId) -> Option<VelocityCommand>) {
        let tick = self.frame.tick + 1;
        let stamp = self.time_of(tick);
        for p in &mut self.frame.poses {
            let (v, omega) = match command(p.agent) {
                Some(c) => self.limits.saturate(c.v, c.omega),
                None => (0.0, 0.0),
            };
            let (x, y, theta) = kinematics::integrate(p.x, p.y, p.theta, v, omega, self.dt);
            *p = Pose { agent: p.agent, tick, stamp, x, y, theta, v, omega };
        }
        if let Some(c) = &self.contact {
            c.resolve(&mut self.frame.poses);
        }
        self.frame.tick = tick;
        self.frame.stamp = stamp;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: &str = "name = \"w\"\nagents = 4\ndt = 0.1\nduration = 1.0\nspeed = 0.1\n";

    #[test]
    fn step_applies_saturated_commands_and_records_them() {
        let s = Scenario::from_toml_str(S, "w.toml").unwrap();
        let mut w = World::new(&s, 3);
        let before = w.frame().clone();
        assert!(before.poses.iter().all(|p| p.v == 0.1 && p.omega == 0.0 && p.tick == 0));
        w.step(|id| (id != 2).then_some(VelocityCommand { agent: id, tick: 0, v: 1.0, omega: 0.5 }));
        let f = w.frame();
        assert_eq!((f.tick, f.stamp), (1, 0.1));
        for (a, b) in before.poses.iter().zip(&f.poses) {
            if a.agent == 2 {
                assert_eq!((b.x, b.y, b.v, b.omega), (a.x, a.y, 0.0, 0.0));
            } else {
                assert_eq!((b.v, b.omega), (0.22, 0.5));
                let expect = kinematics::integrate(a.x, a.y, a.theta, 0.22, 0.5, 0.1);
                assert_eq!((b.x, b.y, b.theta), expect);
            }
        }
    }
}
