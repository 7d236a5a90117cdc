//! Scenario files shipped with the binary, and resolution of a `SCENARIO` argument (a path, or
//! the name of a built-in file).

use std::path::Path;

use stmr_config::{Scenario, ScenarioError};

pub use stmr_config::builtin::BUILTIN;

/// Why a scenario argument could not be turned into a scenario.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read scenario file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error(
        "no scenario file {arg:?}, and no built-in scenario of that name (built-in: {})",
        stmr_config::builtin::names()
    )]
    NotFound { arg: String },
    #[error("scenario {arg:?} is a directory, not a scenario file")]
    Directory { arg: String },
    #[error(transparent)]
    Invalid(#[from] ScenarioError),
}

/// The text of `arg` and the name to use for it in errors: an existing file path wins, then a
/// built-in name (with or without `.toml`, with or without a `deploy/scenarios/` prefix).
pub fn read(arg: Option<&str>) -> Result<(String, String), LoadError> {
    let arg = arg.unwrap_or("default");
    let path = Path::new(arg);
    if path.is_file() {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Read { path: arg.to_owned(), source })?;
        return Ok((text, arg.to_owned()));
    }
    match stmr_config::builtin::find(arg) {
        Some((name, text)) => Ok((text.to_owned(), format!("deploy/scenarios/{name}.toml"))),
        None if path.is_dir() => Err(LoadError::Directory { arg: arg.to_owned() }),
        None => Err(LoadError::NotFound { arg: arg.to_owned() }),
    }
}

/// Read, override and validate a scenario; `seed` (if given) replaces the file's seed.
pub fn load(arg: Option<&str>, overrides: &[String], seed: Option<u64>) -> Result<Scenario, LoadError> {
    let (text, source) = read(arg)?;
    let mut scenario = Scenario::from_toml_with_overrides(&text, &source, overrides)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    Ok(scenario)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scenario_is_valid_and_named_after_its_file() {
        for (name, text) in BUILTIN {
            let s = Scenario::from_toml_str(text, name).unwrap();
            assert_eq!(s.name, *name);
        }
    }

    #[test]
    fn paper_scenarios_state_the_papers_parameters() {
        let s = load(Some("paper-sim-20"), &[], None).unwrap();
        assert_eq!((s.agents, s.dt, s.duration, s.speed, s.controller.gain()), (20, 0.05, 50.0, 0.10, 0.1));
        assert!(s.dwell.enabled);
        assert!((s.dwell.average_dwell_time() - 10f64.ln() / 0.7).abs() < 1e-12);
        assert_eq!(s.render.model, stmr_config::scenario::RenderModel::Point);
        assert!(!load(Some("deploy/scenarios/paper-sim-20-nodwell.toml"), &[], None).unwrap().dwell.enabled);
        assert_eq!(load(Some("connectivity-50"), &[], None).unwrap().agents, 50);
        let t = load(Some("turtlebot-5.toml"), &[], Some(4)).unwrap();
        assert_eq!((t.agents, t.speed, t.dwell.average_dwell_time(), t.duration, t.seed), (5, 0.11, 1.5, 15.0, 4));
        assert_eq!((t.render.pixels, t.render.radius), (360, 0.10));
        assert!(matches!(load(Some("nope"), &[], None), Err(LoadError::NotFound { .. })));
        assert!(matches!(load(Some("/tmp"), &[], None), Err(LoadError::Directory { .. })));
    }
}
