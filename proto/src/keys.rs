//! Key expressions, all under `stmr/<swarm>/`: builders and a parser that are inverses.

use std::fmt;

use crate::msg::AgentId;

/// Top-level prefix of every key.
pub const ROOT: &str = "stmr";
/// Swarm name used when none is given.
pub const DEFAULT_SWARM: &str = "default";

/// A key of the protocol, without its `stmr/<swarm>/` prefix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Key {
    /// `pose/<id>`: one agent's raw pose (per-robot relays).
    Pose(AgentId),
    /// `frame`: every raw pose of one tick, from the simulated world.
    Frame,
    /// `cmd/<id>`: an agent's velocity command.
    Cmd(AgentId),
    /// `attention/<id>`: what an agent attended to.
    Attention(AgentId),
    /// `clock`: the world's tick.
    Clock,
    /// `alive/world`: liveliness token of the world.
    AliveWorld,
    /// `alive/agent/<id>`: liveliness token of an agent.
    AliveAgent(AgentId),
    /// `alive/monitor`: liveliness token of the monitor.
    AliveMonitor,
    /// `world/scenario`: queryable serving the run's scenario.
    Scenario,
    /// `monitor/report`: queryable serving the current metrics snapshot (JSON).
    Report,
    /// `drops/world`: queryable serving the world's drop counters ([`crate::DropCounts`]).
    WorldDrops,
    /// `drops/agent/<id>`: queryable serving an agent's drop counters.
    AgentDrops(AgentId),
    /// `drops/monitor`: queryable serving the monitor's drop counters.
    MonitorDrops,
}

impl Key {
    /// The process a `drops/…` key belongs to, as run summaries name it: `world`, `agent/<id>`,
    /// `monitor`; `None` for every other key.
    #[must_use]
    pub fn drops_process(self) -> Option<String> {
        match self {
            Self::WorldDrops => Some("world".to_owned()),
            Self::AgentDrops(id) => Some(format!("agent/{id}")),
            Self::MonitorDrops => Some("monitor".to_owned()),
            _ => None,
        }
    }
}

/// A swarm name: non-empty, ASCII letters, digits, `-` and `_` only (so it never contains key
/// expression syntax such as `/`, `*`, `$`, `?` or `#`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Swarm(String);

/// Why a swarm name or key was rejected.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum KeyError {
    #[error("swarm name {0:?} must be 1–64 characters of [A-Za-z0-9_-]")]
    BadSwarm(String),
    #[error("key {0:?} is not under `stmr/<swarm>/`")]
    NotStmr(String),
    #[error("key {0:?} is not a known STMR key")]
    Unknown(String),
    #[error("key {0:?} has an agent id that is not a decimal u32")]
    BadId(String),
}

impl Swarm {
    /// Validate a swarm name.
    pub fn new(name: &str) -> Result<Self, KeyError> {
        let ok = !name.is_empty()
            && name.len() <= 64
            && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if ok { Ok(Self(name.to_owned())) } else { Err(KeyError::BadSwarm(name.to_owned())) }
    }

    #[must_use]
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The full key expression of `key` in this swarm.
    #[must_use]
    pub fn key(&self, key: Key) -> String {
        format!("{ROOT}/{}/{key}", self.0)
    }

    /// Key expression matching `key`'s family for every agent (`*` in the id position), or the
    /// key itself when it has no id.
    #[must_use]
    pub fn wildcard(&self, key: Key) -> String {
        let family = match key {
            Key::Pose(_) => "pose/*",
            Key::Cmd(_) => "cmd/*",
            Key::Attention(_) => "attention/*",
            Key::AliveAgent(_) => "alive/agent/*",
            Key::AgentDrops(_) => "drops/agent/*",
            other => return self.key(other),
        };
        format!("{ROOT}/{}/{family}", self.0)
    }

    /// Every process's drop-counter queryable (`drops/**`).
    #[must_use]
    pub fn all_drops(&self) -> String {
        format!("{ROOT}/{}/drops/**", self.0)
    }

    /// Everything of this swarm.
    #[must_use]
    pub fn all(&self) -> String {
        format!("{ROOT}/{}/**", self.0)
    }
}

impl Default for Swarm {
    fn default() -> Self {
        Self(DEFAULT_SWARM.to_owned())
    }
}

impl fmt::Display for Swarm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Pose(id) => write!(f, "pose/{id}"),
            Self::Frame => f.write_str("frame"),
            Self::Cmd(id) => write!(f, "cmd/{id}"),
            Self::Attention(id) => write!(f, "attention/{id}"),
            Self::Clock => f.write_str("clock"),
            Self::AliveWorld => f.write_str("alive/world"),
            Self::AliveAgent(id) => write!(f, "alive/agent/{id}"),
            Self::AliveMonitor => f.write_str("alive/monitor"),
            Self::Scenario => f.write_str("world/scenario"),
            Self::Report => f.write_str("monitor/report"),
            Self::WorldDrops => f.write_str("drops/world"),
            Self::AgentDrops(id) => write!(f, "drops/agent/{id}"),
            Self::MonitorDrops => f.write_str("drops/monitor"),
        }
    }
}

fn parse_id(s: &str, whole: &str) -> Result<AgentId, KeyError> {
    // Canonical decimal only: no sign, no leading zeros (except "0"), so parse∘build is identity.
    let canonical = !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()) && (s == "0" || !s.starts_with('0'));
    if !canonical {
        return Err(KeyError::BadId(whole.to_owned()));
    }
    s.parse().map_err(|_| KeyError::BadId(whole.to_owned()))
}

/// Parse a full key expression into its swarm and key.
pub fn parse(full: &str) -> Result<(Swarm, Key), KeyError> {
    let rest = full.strip_prefix("stmr/").ok_or_else(|| KeyError::NotStmr(full.to_owned()))?;
    let (swarm, tail) = rest.split_once('/').ok_or_else(|| KeyError::NotStmr(full.to_owned()))?;
    let swarm = Swarm::new(swarm).map_err(|_| KeyError::NotStmr(full.to_owned()))?;
    let parts: Vec<&str> = tail.split('/').collect();
    let key = match parts.as_slice() {
        ["pose", id] => Key::Pose(parse_id(id, full)?),
        ["frame"] => Key::Frame,
        ["cmd", id] => Key::Cmd(parse_id(id, full)?),
        ["attention", id] => Key::Attention(parse_id(id, full)?),
        ["clock"] => Key::Clock,
        ["alive", "world"] => Key::AliveWorld,
        ["alive", "agent", id] => Key::AliveAgent(parse_id(id, full)?),
        ["alive", "monitor"] => Key::AliveMonitor,
        ["world", "scenario"] => Key::Scenario,
        ["monitor", "report"] => Key::Report,
        ["drops", "world"] => Key::WorldDrops,
        ["drops", "agent", id] => Key::AgentDrops(parse_id(id, full)?),
        ["drops", "monitor"] => Key::MonitorDrops,
        _ => return Err(KeyError::Unknown(full.to_owned())),
    };
    Ok((swarm, key))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn key() -> impl Strategy<Value = Key> {
        prop_oneof![
            any::<u32>().prop_map(Key::Pose),
            Just(Key::Frame),
            any::<u32>().prop_map(Key::Cmd),
            any::<u32>().prop_map(Key::Attention),
            Just(Key::Clock),
            Just(Key::AliveWorld),
            any::<u32>().prop_map(Key::AliveAgent),
            Just(Key::AliveMonitor),
            Just(Key::Scenario),
            Just(Key::Report),
            Just(Key::WorldDrops),
            any::<u32>().prop_map(Key::AgentDrops),
            Just(Key::MonitorDrops),
        ]
    }

    proptest! {
        #[test]
        fn build_then_parse_is_identity(name in "[A-Za-z0-9_-]{1,64}", k in key()) {
            let swarm = Swarm::new(&name).unwrap();
            prop_assert_eq!(parse(&swarm.key(k)).unwrap(), (swarm, k));
        }

        #[test]
        fn parse_never_panics(s in ".{0,80}") {
            let _ = parse(&s);
        }
    }

    #[test]
    fn examples_and_rejections() {
        let s = Swarm::default();
        assert_eq!(s.key(Key::Cmd(7)), "stmr/default/cmd/7");
        assert_eq!(s.key(Key::AliveAgent(0)), "stmr/default/alive/agent/0");
        assert_eq!(s.wildcard(Key::Attention(0)), "stmr/default/attention/*");
        assert_eq!(s.wildcard(Key::Frame), "stmr/default/frame");
        assert_eq!(s.key(Key::AgentDrops(3)), "stmr/default/drops/agent/3");
        assert_eq!(s.wildcard(Key::AgentDrops(0)), "stmr/default/drops/agent/*");
        assert_eq!(s.all_drops(), "stmr/default/drops/**");
        assert_eq!(Key::AgentDrops(3).drops_process().as_deref(), Some("agent/3"));
        assert_eq!(Key::WorldDrops.drops_process().as_deref(), Some("world"));
        assert_eq!(Key::MonitorDrops.drops_process().as_deref(), Some("monitor"));
        assert_eq!(Key::Frame.drops_process(), None);
        for bad in ["", "a/b", "*", "x$y", "a b", &"x".repeat(65)] {
            assert!(Swarm::new(bad).is_err(), "{bad:?}");
        }
        for bad in [
            "stmr/default/cmd/007",
            "stmr/default/cmd/-1",
            "stmr/default/cmd/4294967296",
            "stmr/default/cmd/",
            "stmr/default/cmd/1/2",
            "stmr/default/nope",
            "other/default/cmd/1",
            "stmr/de*/cmd/1",
            "stmr/default",
            "stmr/default/drops/agent/01",
            "stmr/default/drops/nobody",
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }
}
