//! Fake Turtlebots for tests (no I/O): a unicycle that starts at its fleet offset in the arena
//! (so its odometry frame is exactly the fleet's offset), reports odometry in that frame with
//! seeded noise, and obeys velocity commands within its limits. `stmr-world fake-robots` puts N
//! of them behind a pretend zenoh-bridge-ros2dds.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use stmr_config::fleet::Robot;
use stmr_config::random::{Stream, gaussian, stream_seed};
use stmr_ros2::{Header, Odometry, Quaternion, Time, Twist, Vector3};

use crate::kinematics;

/// Odometry noise: zero-mean Gaussian, standard deviations in metres and radians.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Noise {
    pub xy: f64,
    pub theta: f64,
}

/// One fake robot.
#[derive(Debug, Clone)]
pub struct FakeRobot {
    pub robot: Robot,
    /// True pose in the arena frame.
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    /// Velocity it moves with (the last command, saturated).
    pub v: f64,
    pub omega: f64,
    noise: Noise,
    rng: ChaCha8Rng,
}

impl FakeRobot {
    /// At rest at its fleet offset; noise seeded from `seed` and the robot id.
    #[must_use]
    pub fn new(robot: Robot, noise: Noise, seed: u64) -> Self {
        let o = robot.offset;
        let rng = ChaCha8Rng::seed_from_u64(stream_seed(seed, Stream::Odometry, robot.id));
        Self { robot, x: o.x, y: o.y, theta: o.theta, v: 0.0, omega: 0.0, noise, rng }
    }

    /// Take a velocity command (saturated at the robot's limits, as the robot's driver does).
    pub fn command(&mut self, v: f64, omega: f64) {
        (self.v, self.omega) = self.robot.limits.saturate(v, omega);
    }

    /// Move for `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        (self.x, self.y, self.theta) = kinematics::integrate(self.x, self.y, self.theta, self.v, self.omega, dt);
    }

    /// The odometry it reports now: its true pose in its odometry frame, plus noise.
    pub fn odometry(&mut self, stamp: f64) -> Odometry {
        let (mut x, mut y, mut th) = self.robot.offset.to_odometry(self.x, self.y, self.theta);
        if self.noise.xy > 0.0 {
            x += self.noise.xy * gaussian(&mut self.rng);
            y += self.noise.xy * gaussian(&mut self.rng);
        }
        if self.noise.theta > 0.0 {
            th += self.noise.theta * gaussian(&mut self.rng);
        }
        let mut o = Odometry {
            header: Header { stamp: Time::from_secs_f64(stamp), frame_id: "odom".into() },
            child_frame_id: "base_footprint".into(),
            ..Odometry::default()
        };
        o.pose.pose.position = Vector3 { x, y, z: 0.0 };
        o.pose.pose.orientation = Quaternion::from_yaw(th);
        o.twist.twist = Twist::planar(self.v, self.omega);
        o
    }
}

/// A fixed-latency line: items come out `delay` seconds after they went in, in order.
#[derive(Debug, Clone)]
pub struct Delay<T> {
    delay: f64,
    queue: VecDeque<(f64, T)>,
}

impl<T> Delay<T> {
    #[must_use]
    pub fn new(delay: f64) -> Self {
        Self { delay: delay.max(0.0), queue: VecDeque::new() }
    }

    pub fn push(&mut self, now: f64, item: T) {
        self.queue.push_back((now + self.delay, item));
    }

    /// Everything due at `now`.
    pub fn ready(&mut self, now: f64) -> Vec<T> {
        let mut out = Vec::new();
        while self.queue.front().is_some_and(|(t, _)| *t <= now) {
            if let Some((_, item)) = self.queue.pop_front() {
                out.push(item);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stmr_config::fleet::Fleet;

    fn robot() -> Robot {
        let text = "router = \"tcp/127.0.0.1:7447\"\nscenario = \"x\"\n[[robots]]\nid = 0\nnamespace = \"tb0\"\noffset = { x = 1.0, y = -1.0, theta = 2.0 }\n";
        Fleet::from_toml_str(text, "f.toml").unwrap().robots.remove(0)
    }

    #[test]
    fn starts_at_its_offset_with_odometry_at_the_origin_and_moves_as_commanded() {
        let mut r = FakeRobot::new(robot(), Noise::default(), 1);
        let o = r.odometry(0.0);
        assert_eq!((o.pose.pose.position.x, o.pose.pose.position.y), (0.0, 0.0));
        r.command(5.0, 0.0);
        assert_eq!(r.v, 0.22);
        r.step(1.0);
        // Odometry: straight ahead along its own +x.
        let o = r.odometry(1.0);
        assert!((o.pose.pose.position.x - 0.22).abs() < 1e-12 && o.pose.pose.position.y.abs() < 1e-12);
        // Arena: along heading 2.0 from (1, −1).
        assert!((r.x - (1.0 + 0.22 * 2f64.cos())).abs() < 1e-12 && (r.y - (-1.0 + 0.22 * 2f64.sin())).abs() < 1e-12);
    }

    #[test]
    fn noise_is_seeded_and_of_the_given_size() {
        let n = Noise { xy: 0.01, theta: 0.0 };
        let mut a = FakeRobot::new(robot(), n, 3);
        let mut b = FakeRobot::new(robot(), n, 3);
        let xs: Vec<f64> = (0..2000).map(|_| a.odometry(0.0).pose.pose.position.x).collect();
        let ys: Vec<f64> = (0..2000).map(|_| b.odometry(0.0).pose.pose.position.x).collect();
        assert_eq!(xs, ys);
        let var = xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64;
        assert!((var.sqrt() - 0.01).abs() < 0.001, "σ = {}", var.sqrt());
    }

    #[test]
    fn delay_releases_in_order_after_the_latency() {
        let mut d = Delay::new(0.1);
        d.push(0.0, 1);
        d.push(0.05, 2);
        assert!(d.ready(0.09).is_empty());
        assert_eq!(d.ready(0.1), vec![1]);
        assert_eq!(d.ready(1.0), vec![2]);
    }
}
