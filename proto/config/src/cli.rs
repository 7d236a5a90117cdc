//! The command-line arguments that name a scenario or a fleet, shared by every binary, and the
//! one place that reads the files they name (feature `cli`).

use std::path::{Path, PathBuf};

use crate::fleet::Fleet;
use crate::{Scenario, ScenarioError, builtin};

/// Why a scenario argument could not be turned into a scenario.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read scenario file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("no scenario file {arg:?}, and no built-in scenario of that name (built-in: {})", builtin::names())]
    NotFound { arg: String },
    #[error("scenario {arg:?} is a directory, not a scenario file")]
    Directory { arg: String },
    #[error(transparent)]
    Invalid(#[from] ScenarioError),
    #[error("cannot read fleet file {}: {source}", .path.display())]
    ReadFleet { path: PathBuf, source: std::io::Error },
}

/// The text of `arg` and the name to use for it in errors: an existing file path wins, then a
/// built-in name (with or without `.toml`, with or without a directory).
pub fn read(arg: &str) -> Result<(String, String), LoadError> {
    let path = Path::new(arg);
    if path.is_file() {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Read { path: arg.to_owned(), source })?;
        return Ok((text, arg.to_owned()));
    }
    match builtin::find(arg) {
        Some((name, text)) => Ok((text.to_owned(), builtin::source(name))),
        None if path.is_dir() => Err(LoadError::Directory { arg: arg.to_owned() }),
        None => Err(LoadError::NotFound { arg: arg.to_owned() }),
    }
}

/// Read, override and validate a scenario (`arg`: a file or a built-in name; default
/// `default`); `seed` (if given) replaces the file's seed.
pub fn load(arg: Option<&str>, overrides: &[String], seed: Option<u64>) -> Result<Scenario, LoadError> {
    let (text, source) = read(arg.unwrap_or("default"))?;
    let mut scenario = Scenario::from_toml_with_overrides(&text, &source, overrides)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    Ok(scenario)
}

/// "A scenario file or a built-in name, `--set` and `--seed`", as every binary takes it: the
/// scenario as the first argument or as `--scenario`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ScenarioArgs {
    /// Scenario file, or the name of a built-in scenario (`stmr scenarios`).
    #[arg(value_name = "SCENARIO", id = "scenario_arg")]
    positional: Option<String>,
    /// The scenario, given as an option (as `stmr up` starts its processes).
    #[arg(long = "scenario", value_name = "SCENARIO", conflicts_with = "scenario_arg")]
    flag: Option<String>,
    /// Override a scenario value, e.g. `--set agents=50 --set render.model=point`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed of the initial conditions (overrides the file's).
    #[arg(long)]
    pub seed: Option<u64>,
}

impl ScenarioArgs {
    /// The scenario argument as given, if any.
    #[must_use]
    pub fn name(&self) -> Option<&str> {
        self.positional.as_deref().or(self.flag.as_deref())
    }

    /// Was a scenario named?
    #[must_use]
    pub fn given(&self) -> bool {
        self.name().is_some()
    }

    /// The scenario: the one named (else `default`), its `--set` overrides, then `after` (e.g.
    /// `agents=` from `--agents`), then the seed.
    pub fn load(&self, after: &[String]) -> Result<Scenario, LoadError> {
        self.load_with(None, &[], after)
    }

    /// As [`Self::load`], with `fallback` (text, source) used when no scenario is named, and
    /// `before` applied before `--set` (a fleet file's own overrides).
    pub fn load_with(
        &self,
        fallback: Option<(String, String)>,
        before: &[String],
        after: &[String],
    ) -> Result<Scenario, LoadError> {
        let (text, source) = match (self.name(), fallback) {
            (Some(arg), _) => read(arg)?,
            (None, Some(f)) => f,
            (None, None) => read("default")?,
        };
        let overrides: Vec<String> = before.iter().chain(&self.set).chain(after).cloned().collect();
        let mut scenario = Scenario::from_toml_with_overrides(&text, &source, &overrides)?;
        if let Some(seed) = self.seed {
            scenario.seed = seed;
        }
        Ok(scenario)
    }

    /// The arguments that give a process this scenario (`--scenario X --set … --seed …`).
    #[must_use]
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(n) = self.name() {
            a.extend(["--scenario".to_owned(), n.to_owned()]);
        }
        for s in &self.set {
            a.extend(["--set".to_owned(), s.clone()]);
        }
        if let Some(seed) = self.seed {
            a.extend(["--seed".to_owned(), seed.to_string()]);
        }
        a
    }
}

/// Read and validate a fleet file: the fleet and the file's text.
pub fn load_fleet(path: &Path) -> Result<(Fleet, String), LoadError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| LoadError::ReadFleet { path: path.to_owned(), source })?;
    let fleet = Fleet::from_toml_str(&text, &path.display().to_string())?;
    Ok((fleet, text))
}

/// The scenario a fleet file names: a file relative to the fleet file, else a built-in name.
pub fn fleet_scenario(fleet_path: &Path, fleet: &Fleet) -> Result<(String, String), LoadError> {
    let base = fleet_path.parent().unwrap_or_else(|| Path::new("."));
    let path = base.join(&fleet.scenario);
    if path.is_file() {
        let text = std::fs::read_to_string(&path)
            .map_err(|source| LoadError::Read { path: path.display().to_string(), source })?;
        return Ok((text, path.display().to_string()));
    }
    builtin::find(&fleet.scenario)
        .map(|(name, text)| (text.to_owned(), builtin::source(name)))
        .ok_or_else(|| LoadError::NotFound { arg: format!("{} (named by {})", fleet.scenario, fleet_path.display()) })
}

/// `--fleet FILE`, as the agent, the relay and the fake robots take it.
#[derive(Debug, Clone, clap::Args)]
pub struct FleetArgs {
    /// Fleet file (TOML): robots, namespaces, key mappings, offsets, limits.
    #[arg(long, value_name = "FLEET.toml")]
    pub fleet: PathBuf,
}

impl FleetArgs {
    pub fn load(&self) -> Result<(Fleet, String), LoadError> {
        load_fleet(&self.fleet)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        scenario: ScenarioArgs,
    }

    #[test]
    fn every_builtin_scenario_is_valid_and_named_after_its_file() {
        for (name, text) in builtin::BUILTIN {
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
        assert_eq!(s.render.model, crate::scenario::RenderModel::Point);
        assert!(!load(Some("proto/config/scenarios/paper-sim-20-nodwell.toml"), &[], None).unwrap().dwell.enabled);
        assert_eq!(load(Some("connectivity-50"), &[], None).unwrap().agents, 50);
        let t = load(Some("turtlebot-5.toml"), &[], Some(4)).unwrap();
        assert_eq!((t.agents, t.speed, t.dwell.average_dwell_time(), t.duration, t.seed), (5, 0.11, 1.5, 15.0, 4));
        assert_eq!((t.render.pixels, t.render.radius), (360, 0.10));
        assert!(matches!(load(Some("nope"), &[], None), Err(LoadError::NotFound { .. })));
        assert!(matches!(load(Some("/tmp"), &[], None), Err(LoadError::Directory { .. })));
    }

    #[test]
    fn the_scenario_is_the_first_argument_or_an_option_and_round_trips() {
        let a = Cli::try_parse_from(["x", "turtlebot-5", "--set", "agents=3", "--seed", "9"]).unwrap().scenario;
        let b = Cli::try_parse_from(["x", "--scenario", "turtlebot-5", "--set", "agents=3", "--seed", "9"])
            .unwrap()
            .scenario;
        assert_eq!(a.load(&[]).unwrap(), b.load(&[]).unwrap());
        let c = Cli::try_parse_from(std::iter::once("x".to_owned()).chain(a.to_args())).unwrap().scenario;
        assert_eq!(c.load(&[]).unwrap(), a.load(&[]).unwrap());
        assert_eq!(a.load(&[]).unwrap().agents, 3);
        assert!(Cli::try_parse_from(["x", "default", "--scenario", "turtlebot-5"]).is_err());
        assert_eq!(Cli::try_parse_from(["x"]).unwrap().scenario.load(&[]).unwrap().name, "default");
    }
}
