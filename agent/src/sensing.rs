//! Imperfect perception (scenario `[sensing]`): what an agent perceives at tick k is the frame of
//! tick k − L (L = the latency in ticks; the oldest frame it has while fewer than L have
//! arrived), with every neighbour's position and heading perturbed by independent Gaussian noise
//! from a seeded per-agent stream. The agent's own pose is delayed but not perturbed: an agent
//! knows its own motion (odometry), but sees its neighbours late and imprecisely.
//!
//! The delay counts frames received: in lockstep (and in process) that is exactly L ticks; a
//! real-time agent that misses frames sees correspondingly older ones.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use stmr_config::Scenario;
use stmr_config::random::{Stream, gaussian, stream_seed};
use stmr_proto::{AgentId, PoseFrame, wrap_angle};

/// One agent's perception state: recent frames and its noise stream.
#[derive(Debug, Clone)]
pub struct Sensor {
    id: AgentId,
    latency: usize,
    position_noise: f64,
    heading_noise: f64,
    history: VecDeque<PoseFrame>,
    rng: ChaCha8Rng,
}

impl Sensor {
    /// Agent `id`'s sensor, or `None` when the scenario's perception is perfect.
    #[must_use]
    pub fn new(id: AgentId, scenario: &Scenario) -> Option<Self> {
        let s = &scenario.sensing;
        if s.is_perfect() {
            return None;
        }
        let seed = s.seed.unwrap_or(scenario.seed);
        let stream = stream_seed(seed, Stream::Sensing, id);
        let latency = scenario.latency_ticks();
        Some(Self {
            id,
            latency,
            position_noise: s.position_noise,
            heading_noise: s.heading_noise,
            history: VecDeque::with_capacity(latency + 1),
            rng: ChaCha8Rng::seed_from_u64(stream),
        })
    }

    /// The latency in ticks.
    #[must_use]
    pub fn latency(&self) -> usize {
        self.latency
    }

    /// What the agent perceives when `frame` arrives: a delayed, noisy copy labelled with
    /// `frame`'s tick and stamp (so decisions stay in step with the world).
    pub fn perceive(&mut self, frame: &PoseFrame) -> PoseFrame {
        self.history.push_back(frame.clone());
        while self.history.len() > self.latency + 1 {
            self.history.pop_front();
        }
        // The delayed frame, unless it predates this agent (then the current one).
        let delayed = self.history.front().filter(|f| f.get(self.id).is_some()).unwrap_or(frame);
        let mut out = PoseFrame { tick: frame.tick, stamp: frame.stamp, poses: delayed.poses.clone() };
        for p in &mut out.poses {
            if p.agent == self.id {
                continue;
            }
            if self.position_noise > 0.0 {
                p.x += self.position_noise * gaussian(&mut self.rng);
                p.y += self.position_noise * gaussian(&mut self.rng);
            }
            if self.heading_noise > 0.0 {
                p.theta = wrap_angle(p.theta + self.heading_noise * gaussian(&mut self.rng));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stmr_proto::Pose;

    fn scenario(extra: &str) -> Scenario {
        let text = format!("name = \"s\"\nagents = 3\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n{extra}");
        Scenario::from_toml_str(&text, "test.toml").unwrap()
    }

    fn frame(tick: u64) -> PoseFrame {
        let poses = (0..3)
            .map(|a| Pose {
                agent: a,
                tick,
                stamp: tick as f64 * 0.05,
                x: tick as f64 + f64::from(a),
                y: -f64::from(a),
                theta: 0.1 * f64::from(a),
                v: 0.1,
                omega: 0.0,
            })
            .collect();
        PoseFrame { tick, stamp: tick as f64 * 0.05, poses }
    }

    #[test]
    fn perfect_perception_has_no_sensor() {
        assert!(Sensor::new(0, &scenario("")).is_none());
    }

    #[test]
    fn latency_delays_every_pose_by_whole_ticks_and_keeps_the_current_tick() {
        let s = scenario("[sensing]\nlatency = 0.1\n");
        let mut sensor = Sensor::new(1, &s).unwrap();
        assert_eq!(sensor.latency(), 2);
        for k in 0..10 {
            let p = sensor.perceive(&frame(k));
            assert_eq!((p.tick, p.stamp), (k, k as f64 * 0.05));
            // Tick k sees the world of tick max(k − 2, 0), exactly (no noise configured).
            assert_eq!(p.poses, frame(k.saturating_sub(2)).poses);
        }
    }

    #[test]
    fn noise_has_the_configured_spread_and_spares_the_agent_itself() {
        let s = scenario("[sensing]\nposition_noise = 0.02\nheading_noise = 0.05\nseed = 9\n");
        let mut sensor = Sensor::new(0, &s).unwrap();
        let (mut sx, mut sxx, mut st, mut stt) = (0.0, 0.0, 0.0, 0.0);
        let n = 20_000;
        for k in 0..n {
            let truth = frame(k);
            let p = sensor.perceive(&truth);
            assert_eq!(p.poses[0], truth.poses[0], "own pose is not perturbed");
            let dx = p.poses[2].x - truth.poses[2].x;
            let dt = wrap_angle(p.poses[1].theta - truth.poses[1].theta);
            sx += dx;
            sxx += dx * dx;
            st += dt;
            stt += dt * dt;
        }
        let n = n as f64;
        // Sample mean within 4 standard errors of 0, sample σ within 3 % of the configured σ.
        assert!((sx / n).abs() < 4.0 * 0.02 / n.sqrt());
        assert!(((sxx / n).sqrt() / 0.02 - 1.0).abs() < 0.03);
        assert!((st / n).abs() < 4.0 * 0.05 / n.sqrt());
        assert!(((stt / n).sqrt() / 0.05 - 1.0).abs() < 0.03);
    }

    #[test]
    fn noise_is_seeded_per_agent() {
        let s = scenario("[sensing]\nposition_noise = 0.02\n");
        let run = |id| {
            let mut sensor = Sensor::new(id, &s).unwrap();
            (0..5).map(|k| sensor.perceive(&frame(k)).poses[2].x).collect::<Vec<_>>()
        };
        assert_eq!(run(0), run(0));
        assert_ne!(run(0), run(1));
    }
}
