//! Configuration of the STMR swarm: scenario files (the schema, its defaults and its errors,
//! which name the file, the line and the field), fleet files for real robots, and the built-in
//! scenarios shipped in `proto/config/scenarios/`, and the seeds of the run's random streams.
//!
//! No I/O: callers read the files and hand over their text, except for the `cli` feature, the
//! command-line arguments every binary shares to name a scenario or a fleet, which read them.

pub mod builtin;
#[cfg(feature = "cli")]
pub mod cli;
pub mod fleet;
pub mod random;
pub mod scenario;
mod spans;

pub use scenario::{Scenario, ScenarioError};

/// The scenario travels on the wire too: the world serves it on `world/scenario`.
impl stmr_proto::Message for Scenario {
    const KIND: &'static str = "scenario";
    fn validate(&self) -> Result<(), stmr_proto::Invalid> {
        self.check()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
    use super::Scenario;
    use stmr_proto::{decode, encode};

    #[test]
    fn scenario_round_trips_through_the_codec() {
        let s = Scenario::from_toml_str(crate::scenario::tests::MINIMAL, "minimal.toml").unwrap();
        assert_eq!(decode::<Scenario>(&encode(&s).unwrap()).unwrap(), s);
    }

    #[test]
    fn garbage_never_panics_the_scenario_decoder() {
        use rand::{RngExt, SeedableRng};
        let good = encode(&Scenario::from_toml_str(crate::scenario::tests::MINIMAL, "minimal.toml").unwrap()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..5000 {
            let mut bytes = good.clone();
            let n = rng.random_range(1..8);
            for _ in 0..n {
                let i = rng.random_range(0..bytes.len());
                bytes[i] = rng.random();
            }
            bytes.truncate(rng.random_range(0..=bytes.len()));
            if let Ok(s) = decode::<Scenario>(&bytes) {
                assert!(s.check().is_ok());
            }
        }
    }
}
