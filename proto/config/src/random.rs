//! The swarm's random streams: which seed each one starts from, and the one Gaussian sampler.
//!
//! Every random stream of a run is a `ChaCha8Rng` seeded with [`stream_seed`] of the run's seed,
//! the stream's purpose and the agent (or robot) it belongs to, so two processes that agree on
//! the scenario draw the same numbers, and no two streams of a run coincide.

use rand::{Rng, RngExt};

/// What a random stream is for. Each purpose has its own odd multiplier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// A controller's own noise (Vicsek's uniform heading noise), seeded from the scenario seed.
    Controller,
    /// Imperfect perception (scenario `[sensing]`), seeded from `sensing.seed` or the scenario's.
    Sensing,
    /// A fake robot's odometry noise (`stmr-world fake-robots`).
    Odometry,
    /// A camera's sensor noise (`render.flow = "image"`), seeded from `camera.seed` or the
    /// scenario's.
    Camera,
    /// The walls' texture, one for the whole world (id 0), seeded like the camera's noise.
    Walls,
}

impl Stream {
    const fn multiplier(self) -> u64 {
        match self {
            // The golden-ratio and SplitMix64 constants (all odd, so i ↦ i·m is a bijection).
            Self::Controller => 0x9E37_79B9_7F4A_7C15,
            Self::Sensing => 0xD1B5_4A32_D192_ED03,
            Self::Odometry => 0xBF58_476D_1CE4_E5B9,
            // MurmurHash3's and xxHash's 64-bit primes.
            Self::Camera => 0xC4CE_B9FE_1A85_EC53,
            Self::Walls => 0x9E37_79B1_85EB_CA87,
        }
    }
}

/// The seed of stream `stream` of agent `id` in a run seeded `seed`:
/// `seed ^ (id + 1)·m_stream (mod 2⁶⁴)`.
///
/// For one `seed`, distinct (stream, id) pairs give distinct seeds (the multipliers are odd, so
/// each stream's map of ids is injective, and their images over the ids a swarm can have do not
/// meet). The controller and sensing streams are the ones every recorded run and figure used.
#[must_use]
pub fn stream_seed(seed: u64, stream: Stream, id: u32) -> u64 {
    seed ^ (u64::from(id) + 1).wrapping_mul(stream.multiplier())
}

/// A standard normal sample by Box–Muller. It takes exactly two uniform draws and keeps only the
/// cosine value, so each sample uses a fixed share of the stream.
pub fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // 1 − U ∈ (0, 1], so the logarithm is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashSet;

    #[test]
    fn distinct_purposes_and_ids_get_distinct_streams() {
        for seed in [0, 1, 42, 0xDEAD_BEEF, u64::MAX] {
            let mut seen = HashSet::new();
            for stream in [Stream::Controller, Stream::Sensing, Stream::Odometry, Stream::Camera, Stream::Walls] {
                for id in 0..crate::scenario::MAX_AGENTS {
                    assert!(seen.insert(stream_seed(seed, stream, id)), "seed {seed}: {stream:?} {id} collides");
                }
            }
        }
        // The streams of recorded runs: agent 0 of seed 1, agent 3 of sensing seed 2.
        assert_eq!(stream_seed(1, Stream::Controller, 0), 0x9E37_79B9_7F4A_7C14);
        assert_eq!(stream_seed(2, Stream::Sensing, 3), 4u64.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ 2);
    }

    #[test]
    fn gaussian_has_zero_mean_unit_variance_and_normal_tails() {
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let n = n as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        // Standard errors of N(0, 1): mean 1/√n, sample variance √(2/(n − 1)); allow 4 of each.
        assert!(mean.abs() < 4.0 / n.sqrt(), "mean {mean}");
        assert!((var - 1.0).abs() < 4.0 * (2.0 / (n - 1.0)).sqrt(), "variance {var}");
        // P(|Z| > 1.96) = 0.05: the tail share within 4 binomial standard errors.
        let tail = xs.iter().filter(|x| x.abs() > 1.959_964).count() as f64 / n;
        assert!((tail - 0.05).abs() < 4.0 * (0.05 * 0.95 / n).sqrt(), "tail {tail}");
        assert!(xs.iter().all(|x| x.is_finite()));
    }
}
