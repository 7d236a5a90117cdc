//! The scenario files shipped in `proto/config/scenarios/`, built into the binaries that need them
//! (`stmr`, and `stmr-world relay` for fleets that name a scenario), so they work from any
//! directory. One list: `stmr scenarios` prints it.

/// (name, file text) of every built-in scenario.
/// The built-in scenario `arg` names, with or without `.toml` and a leading directory
/// (`turtlebot-5`, `turtlebot-5.toml`, `proto/config/scenarios/turtlebot-5.toml`): its name and text.
#[must_use]
pub fn find(arg: &str) -> Option<(&'static str, &'static str)> {
    let stem = arg.rsplit('/').next().unwrap_or(arg);
    let stem = stem.strip_suffix(".toml").unwrap_or(stem);
    BUILTIN.iter().find(|(name, _)| *name == stem).copied()
}

/// How a built-in scenario is named in messages: the file it was built from.
#[must_use]
pub fn source(name: &str) -> String {
    format!("proto/config/scenarios/{name}.toml")
}

/// The built-in scenarios' names, comma-separated (for error messages).
#[must_use]
pub fn names() -> String {
    BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

pub const BUILTIN: &[(&str, &str)] = &[
    ("default", include_str!("../scenarios/default.toml")),
    ("paper-sim-20", include_str!("../scenarios/paper-sim-20.toml")),
    ("paper-sim-20-nodwell", include_str!("../scenarios/paper-sim-20-nodwell.toml")),
    ("connectivity-50", include_str!("../scenarios/connectivity-50.toml")),
    ("turtlebot-5", include_str!("../scenarios/turtlebot-5.toml")),
    ("paper-comp-a", include_str!("../scenarios/paper-comp-a.toml")),
];
