//! Key expressions, all under `stmr/<swarm>/`: the key table, builders and a parser that are
//! inverses.
//!
//! [`TABLE`] is the one place that says, for every key family, what it carries and who writes
//! and reads it ([`Key::spec`]). The builders and the parser follow its patterns, docs/security.md's
//! key list is [`markdown_table`] (a test compares them), the site router's access control
//! (`stmr deploy render --tls`) is derived from [`Swarm::writes`] and [`Swarm::reads`], and a
//! process gets the key expressions it subscribes to from [`Swarm::reader_key`] and those it
//! declares from [`Swarm::writer_key`], which refuse what the table does not list.

use std::fmt::{self, Write as _};

use crate::msg::AgentId;

/// Top-level prefix of every key.
pub const ROOT: &str = "stmr";
/// Swarm name used when none is given.
pub const DEFAULT_SWARM: &str = "default";

/// A key of the protocol, without its `stmr/<swarm>/` prefix. What each one carries, and who
/// writes and reads it, is its [`Key::spec`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Key {
    /// `pose/<id>`: one agent's raw pose (reserved for per-robot relays).
    Pose(AgentId),
    /// `frame`: every raw pose of one tick, from the world.
    Frame,
    /// `near/<id>`: the poses of one tick within agent `<id>`'s vision range, from the world.
    Near(AgentId),
    /// `cmd/<id>`: an agent's velocity command and what it attended to.
    Cmd(AgentId),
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

/// Who takes part in the protocol. A process has one role; what it writes and reads is the
/// [`TABLE`]'s, nothing else.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The simulated world (`stmr-world`) or, with real robots, the relay (`stmr-world relay`).
    World,
    /// An agent (`stmr-agent --id k`). It writes the keys of its own id only.
    Agent,
    /// The monitor (`stmr-monitor`).
    Monitor,
    /// The launcher `stmr up`, which follows the clock to show progress (local runs only).
    Launcher,
    /// Any other Zenoh client: scripts, dashboards, tests (`tests/python/query_report.py`).
    Tool,
}

impl Role {
    /// Every role.
    pub const ALL: [Self; 5] = [Self::World, Self::Agent, Self::Monitor, Self::Launcher, Self::Tool];

    /// The role's name as the key table's documentation writes it (plural for agents and tools).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::World => "world",
            Self::Agent => "agents",
            Self::Monitor => "monitor",
            Self::Launcher => "launcher",
            Self::Tool => "tools",
        }
    }

    /// Whether this role writes and reads only the keys of its own id (`cmd/k`, `near/k` for
    /// agent k) rather than every id of a family.
    #[must_use]
    pub const fn owns_its_id(self) -> bool {
        matches!(self, Self::Agent)
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a key family is on Zenoh. Writers put, serve or declare it; readers subscribe to it,
/// query it or watch it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Writers put samples (declared publishers); readers subscribe.
    Publication,
    /// Writers declare a queryable and reply; readers query.
    Queryable,
    /// Writers declare a liveliness token; readers watch it (liveliness subscriber or query).
    Token,
}

impl Kind {
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Publication => "publication",
            Self::Queryable => "queryable",
            Self::Token => "liveliness token",
        }
    }
}

/// One row of the key table: a key family and everything the protocol says about it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeySpec {
    /// The family, as its key with id 0 when it has an id.
    pub family: Key,
    /// The key under `stmr/<swarm>/`, with `<id>` for the agent id: `cmd/<id>`.
    pub pattern: &'static str,
    /// What readers subscribe to or query (under `stmr/<swarm>/`): the family's wildcard
    /// (`cmd/*`), the key itself, or a wider expression (`drops/**`: every process's counters
    /// in one query).
    pub read_as: &'static str,
    pub kind: Kind,
    /// What a sample or reply carries: a type of this crate, `Scenario` (`stmr-config`), `JSON`,
    /// or nothing (tokens).
    pub message: &'static str,
    /// Who publishes, serves or declares it. An agent only under its own id.
    pub writers: &'static [Role],
    /// Who subscribes to it, queries it or watches it.
    pub readers: &'static [Role],
    /// One line of documentation (markdown).
    pub doc: &'static str,
}

impl KeySpec {
    /// Whether the family has an agent id (`<id>` in its pattern).
    #[must_use]
    pub fn has_id(&self) -> bool {
        self.family.id().is_some()
    }

    #[must_use]
    pub fn is_written_by(&self, role: Role) -> bool {
        self.writers.contains(&role)
    }

    #[must_use]
    pub fn is_read_by(&self, role: Role) -> bool {
        self.readers.contains(&role)
    }
}

/// Every key family of the protocol, one row each, in the order the documentation lists them.
pub const TABLE: [KeySpec; 13] = [
    Key::Frame.spec(),
    Key::Near(0).spec(),
    Key::Cmd(0).spec(),
    Key::Clock.spec(),
    Key::AliveWorld.spec(),
    Key::AliveAgent(0).spec(),
    Key::AliveMonitor.spec(),
    Key::Scenario.spec(),
    Key::Report.spec(),
    Key::WorldDrops.spec(),
    Key::AgentDrops(0).spec(),
    Key::MonitorDrops.spec(),
    Key::Pose(0).spec(),
];

impl Key {
    /// This key's row of the key table. The match is exhaustive: a key without a row does not
    /// compile.
    #[must_use]
    pub const fn spec(self) -> KeySpec {
        use Role::{Agent, Launcher, Monitor, Tool, World};
        const DROPS: &[Role] = &[World, Monitor];
        let (family, pattern, read_as, kind, message, writers, readers, doc): (
            Key,
            &str,
            &str,
            Kind,
            &str,
            &'static [Role],
            &'static [Role],
            &str,
        ) = match self {
            Self::Frame => (
                Self::Frame,
                "frame",
                "frame",
                Kind::Publication,
                "FrameMsg",
                &[World],
                // The world too: a frame of its run that it did not publish is forged.
                &[World, Agent, Monitor],
                "the run, and all raw poses of tick k sorted by id: **one message per reader per tick**; with near frames, agents take `near/<id>` instead (unless `stmr-agent --whole-frame`)",
            ),
            Self::Near(_) => (
                Self::Near(0),
                "near/<id>",
                "near/*",
                Kind::Publication,
                "FrameMsg",
                &[World],
                // An agent its own only; the world every one, to tell forged ones.
                &[World, Agent],
                "the run, and the raw poses of tick k within agent `<id>`'s vision range, sorted by id: what `frame` would give it after its range, when `sensing.frames` sends near frames",
            ),
            Self::Cmd(_) => (
                Self::Cmd(0),
                "cmd/<id>",
                "cmd/*",
                Kind::Publication,
                "CmdMsg",
                &[Agent],
                &[World, Monitor],
                "the run, the velocity command of tick k and its attention report (edges, each with its coupling and feedback weight; tracked target, STMD peak, bearing, switch flag, dwell tokens): **one message per agent per tick**",
            ),
            Self::Clock => (
                Self::Clock,
                "clock",
                "clock",
                Kind::Publication,
                "ClockTick",
                &[World],
                &[Agent, Monitor, Launcher],
                "the run, tick, stamp, dt, mode, run length, every 5 % of the run and at most every 100 ms otherwise; `finished` on the last one",
            ),
            Self::AliveWorld => {
                (Self::AliveWorld, "alive/world", "alive/world", Kind::Token, "", &[World], &[], "the world's presence")
            }
            Self::AliveAgent(_) => (
                Self::AliveAgent(0),
                "alive/agent/<id>",
                "alive/agent/*",
                Kind::Token,
                "",
                &[Agent],
                &[World, Monitor],
                "an agent's presence: the world waits for it, and stops it when the token goes",
            ),
            Self::AliveMonitor => (
                Self::AliveMonitor,
                "alive/monitor",
                "alive/monitor",
                Kind::Token,
                "",
                &[Monitor],
                &[World],
                "the monitor's presence",
            ),
            Self::Scenario => (
                Self::Scenario,
                "world/scenario",
                "world/scenario",
                Kind::Queryable,
                "Scenario",
                &[World],
                &[Agent, Monitor],
                "the resolved scenario, so an agent needs only `--id` and an endpoint",
            ),
            Self::Report => (
                Self::Report,
                "monitor/report",
                "monitor/report",
                Kind::Queryable,
                "JSON",
                &[Monitor],
                &[Tool],
                "the monitor's current snapshot",
            ),
            Self::WorldDrops => (
                Self::WorldDrops,
                "drops/world",
                "drops/**",
                Kind::Queryable,
                "DropCounts",
                &[World],
                DROPS,
                "the world's drop counters by `key/reason`",
            ),
            Self::AgentDrops(_) => (
                Self::AgentDrops(0),
                "drops/agent/<id>",
                "drops/**",
                Kind::Queryable,
                "DropCounts",
                &[Agent],
                DROPS,
                "an agent's drop counters by `key/reason`",
            ),
            Self::MonitorDrops => (
                Self::MonitorDrops,
                "drops/monitor",
                "drops/**",
                Kind::Queryable,
                "DropCounts",
                &[Monitor],
                DROPS,
                "the monitor's drop counters by `key/reason`",
            ),
            Self::Pose(_) => (
                Self::Pose(0),
                "pose/<id>",
                "pose/*",
                Kind::Publication,
                "Pose",
                &[],
                &[],
                "one agent's raw pose: reserved for per-robot relays (the world sends `frame` instead)",
            ),
        };
        KeySpec { family, pattern, read_as, kind, message, writers, readers, doc }
    }

    /// The agent id of a key that has one (`cmd/3` → 3).
    #[must_use]
    pub const fn id(self) -> Option<AgentId> {
        match self {
            Self::Pose(id) | Self::Near(id) | Self::Cmd(id) | Self::AliveAgent(id) | Self::AgentDrops(id) => Some(id),
            Self::Frame
            | Self::Clock
            | Self::AliveWorld
            | Self::AliveMonitor
            | Self::Scenario
            | Self::Report
            | Self::WorldDrops
            | Self::MonitorDrops => None,
        }
    }

    /// The key of the same family with id `id` (itself when the family has no id).
    #[must_use]
    pub const fn with_id(self, id: AgentId) -> Self {
        match self {
            Self::Pose(_) => Self::Pose(id),
            Self::Near(_) => Self::Near(id),
            Self::Cmd(_) => Self::Cmd(id),
            Self::AliveAgent(_) => Self::AliveAgent(id),
            Self::AgentDrops(_) => Self::AgentDrops(id),
            other => other,
        }
    }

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

/// The key table as a markdown table, for docs/security.md (between `<!-- keys:begin -->` and
/// `<!-- keys:end -->`; a test of this crate compares them).
#[must_use]
pub fn markdown_table() -> String {
    let roles = |spec: &KeySpec, roles: &[Role]| {
        let names: Vec<String> = roles
            .iter()
            .map(|r| if r.owns_its_id() && spec.has_id() { "agent `<id>`".to_owned() } else { r.to_string() })
            .collect();
        if names.is_empty() { "—".to_owned() } else { names.join(", ") }
    };
    let mut out = String::from("| key | kind | payload | written by | read by | what |\n|---|---|---|---|---|---|\n");
    for spec in &TABLE {
        let message = match spec.message {
            "" => "—".to_owned(),
            "JSON" => "JSON".to_owned(),
            ty => format!("`{ty}`"),
        };
        let read = if spec.read_as == spec.pattern || spec.read_as == spec.pattern.replace("<id>", "*") {
            String::new()
        } else {
            format!(" (as `{}`)", spec.read_as)
        };
        let _ = writeln!(
            out,
            "| `{}` | {} | {message} | {} | {}{read} | {} |",
            spec.pattern,
            spec.kind.name(),
            roles(spec, spec.writers),
            roles(spec, spec.readers),
            spec.doc,
        );
    }
    out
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
    #[error("the key table does not let the {role} write `{pattern}`")]
    NotWriter { role: Role, pattern: &'static str },
    #[error("the key table does not let the {role} read `{pattern}`")]
    NotReader { role: Role, pattern: &'static str },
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
        format!("{ROOT}/{}/{}", self.0, key.spec().pattern.replace("<id>", "*"))
    }

    /// [`Swarm::wildcard`] in every swarm (`stmr/*/cmd/*`): a router's rules for all of them.
    #[must_use]
    pub fn any_swarm(key: Key) -> String {
        format!("{ROOT}/*/{}", key.spec().pattern.replace("<id>", "*"))
    }

    /// The key expression readers of `key`'s family subscribe to or query: its
    /// [`KeySpec::read_as`] (`stmr/<swarm>/cmd/*`, `…/frame`, `…/drops/**`).
    #[must_use]
    pub fn read_expr(&self, key: Key) -> String {
        format!("{ROOT}/{}/{}", self.0, key.spec().read_as)
    }

    /// What `role` subscribes to, queries or watches for `key`'s family ([`Self::read_expr`];
    /// `key` itself for a role that [owns its id](Role::owns_its_id): agent 3 reads `near/3`), or
    /// an error when the key table does not list `role` among its readers.
    pub fn reader_key(&self, role: Role, key: Key) -> Result<String, KeyError> {
        let spec = key.spec();
        if spec.is_read_by(role) && role.owns_its_id() && spec.has_id() {
            Ok(self.key(key))
        } else if spec.is_read_by(role) {
            Ok(self.read_expr(key))
        } else {
            Err(KeyError::NotReader { role, pattern: spec.pattern })
        }
    }

    /// What `role` publishes, serves or declares for `key` ([`Self::key`]: an agent passes its
    /// own id), or an error when the key table does not list `role` among its writers.
    pub fn writer_key(&self, role: Role, key: Key) -> Result<String, KeyError> {
        let spec = key.spec();
        if spec.is_written_by(role) {
            Ok(self.key(key))
        } else {
            Err(KeyError::NotWriter { role, pattern: spec.pattern })
        }
    }

    /// Every key expression `role` writes, with its row of the table. A role that
    /// [owns its id](Role::owns_its_id) writes the families with an id under `id` only
    /// (`cmd/3` for agent 3); any other role, or `id` `None`, every id (`pose/*`).
    #[must_use]
    pub fn writes(&self, role: Role, id: Option<AgentId>) -> Vec<(KeySpec, String)> {
        TABLE
            .iter()
            .filter(|spec| spec.is_written_by(role))
            .map(|spec| {
                let expr = match id {
                    Some(id) if role.owns_its_id() => self.key(spec.family.with_id(id)),
                    _ => self.wildcard(spec.family),
                };
                (*spec, expr)
            })
            .collect()
    }

    /// Every key expression `role` reads ([`Self::read_expr`]), with its row of the table; a
    /// role that [owns its id](Role::owns_its_id) reads the families with an id under `id` only
    /// (`near/3` for agent 3), as it writes them.
    #[must_use]
    pub fn reads(&self, role: Role, id: Option<AgentId>) -> Vec<(KeySpec, String)> {
        TABLE
            .iter()
            .filter(|spec| spec.is_read_by(role))
            .map(|spec| {
                let expr = match id {
                    Some(id) if role.owns_its_id() && spec.has_id() => self.key(spec.family.with_id(id)),
                    _ => self.read_expr(spec.family),
                };
                (*spec, expr)
            })
            .collect()
    }

    /// Every process's drop-counter queryable (`drops/**`).
    #[must_use]
    pub fn all_drops(&self) -> String {
        self.read_expr(Key::WorldDrops)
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
        let pattern = self.spec().pattern;
        match (self.id(), pattern.split_once("<id>")) {
            (Some(id), Some((before, after))) => write!(f, "{before}{id}{after}"),
            _ => f.write_str(pattern),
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

/// Parse a full key expression into its swarm and key: the inverse of [`Swarm::key`], for
/// every family of the [`TABLE`].
pub fn parse(full: &str) -> Result<(Swarm, Key), KeyError> {
    let rest = full.strip_prefix("stmr/").ok_or_else(|| KeyError::NotStmr(full.to_owned()))?;
    let (swarm, tail) = rest.split_once('/').ok_or_else(|| KeyError::NotStmr(full.to_owned()))?;
    let swarm = Swarm::new(swarm).map_err(|_| KeyError::NotStmr(full.to_owned()))?;
    for spec in &TABLE {
        match spec.pattern.split_once("<id>") {
            None if tail == spec.pattern => return Ok((swarm, spec.family)),
            None => {}
            Some((before, after)) => {
                let id = tail.strip_prefix(before).and_then(|t| t.strip_suffix(after));
                if let Some(id) = id.filter(|id| !id.contains('/')) {
                    return Ok((swarm, spec.family.with_id(parse_id(id, full)?)));
                }
            }
        }
    }
    Err(KeyError::Unknown(full.to_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn key() -> impl Strategy<Value = Key> {
        prop_oneof![
            any::<u32>().prop_map(Key::Pose),
            Just(Key::Frame),
            any::<u32>().prop_map(Key::Near),
            any::<u32>().prop_map(Key::Cmd),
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
        fn every_key_has_its_family_in_the_table_once(k in key()) {
            let rows: Vec<&KeySpec> = TABLE.iter().filter(|s| s.family == k.with_id(0)).collect();
            prop_assert_eq!(rows.len(), 1);
            prop_assert_eq!(*rows[0], k.spec());
            prop_assert_eq!(k.id().is_some(), k.spec().pattern.contains("<id>"));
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
        assert_eq!(s.wildcard(Key::Cmd(0)), "stmr/default/cmd/*");
        assert_eq!(s.wildcard(Key::Frame), "stmr/default/frame");
        assert_eq!(s.key(Key::AgentDrops(3)), "stmr/default/drops/agent/3");
        assert_eq!(s.wildcard(Key::AgentDrops(0)), "stmr/default/drops/agent/*");
        assert_eq!(s.all_drops(), "stmr/default/drops/**");
        assert_eq!(Swarm::any_swarm(Key::Cmd(3)), "stmr/*/cmd/*");
        assert_eq!(Swarm::any_swarm(Key::Frame), "stmr/*/frame");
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
            "stmr/default/attention/1",
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_table_says_who_writes_and_reads_what() {
        let s = Swarm::new("s").unwrap();
        let pairs = |v: Vec<(KeySpec, String)>| v.into_iter().map(|(_, e)| e).collect::<Vec<_>>();
        assert_eq!(
            pairs(s.writes(Role::Agent, Some(2))),
            ["stmr/s/cmd/2", "stmr/s/alive/agent/2", "stmr/s/drops/agent/2"]
        );
        assert_eq!(
            pairs(s.writes(Role::World, None)),
            [
                "stmr/s/frame",
                "stmr/s/near/*",
                "stmr/s/clock",
                "stmr/s/alive/world",
                "stmr/s/world/scenario",
                "stmr/s/drops/world"
            ]
        );
        assert_eq!(
            pairs(s.writes(Role::Monitor, Some(7))),
            ["stmr/s/alive/monitor", "stmr/s/monitor/report", "stmr/s/drops/monitor"]
        );
        assert_eq!(
            pairs(s.reads(Role::Agent, Some(2))),
            ["stmr/s/frame", "stmr/s/near/2", "stmr/s/clock", "stmr/s/world/scenario"]
        );
        assert_eq!(
            pairs(s.reads(Role::World, None)),
            [
                "stmr/s/frame",
                "stmr/s/near/*",
                "stmr/s/cmd/*",
                "stmr/s/alive/agent/*",
                "stmr/s/alive/monitor",
                "stmr/s/drops/**",
                "stmr/s/drops/**",
                "stmr/s/drops/**"
            ]
        );
        assert_eq!(pairs(s.reads(Role::Launcher, None)), ["stmr/s/clock"]);
        assert_eq!(pairs(s.reads(Role::Tool, None)), ["stmr/s/monitor/report"]);
        assert!(s.writes(Role::Launcher, None).is_empty() && s.writes(Role::Tool, None).is_empty());

        assert_eq!(s.writer_key(Role::Agent, Key::Cmd(4)).unwrap(), "stmr/s/cmd/4");
        assert_eq!(s.reader_key(Role::World, Key::Cmd(4)).unwrap(), "stmr/s/cmd/*");
        assert_eq!(s.reader_key(Role::Monitor, Key::AgentDrops(0)).unwrap(), "stmr/s/drops/**");
        assert_eq!(s.reader_key(Role::Agent, Key::Frame).unwrap(), "stmr/s/frame");
        assert_eq!(s.reader_key(Role::Agent, Key::Near(5)).unwrap(), "stmr/s/near/5");
        assert_eq!(s.reader_key(Role::World, Key::Near(5)).unwrap(), "stmr/s/near/*");
        assert!(s.reader_key(Role::Monitor, Key::Near(5)).is_err());
        assert_eq!(
            s.writer_key(Role::World, Key::Cmd(4)),
            Err(KeyError::NotWriter { role: Role::World, pattern: "cmd/<id>" })
        );
        assert_eq!(
            s.reader_key(Role::Agent, Key::Cmd(4)),
            Err(KeyError::NotReader { role: Role::Agent, pattern: "cmd/<id>" })
        );
        assert!(s.writer_key(Role::World, Key::Pose(0)).is_err(), "pose/<id> is reserved");
    }

    #[test]
    fn payload_names_are_the_types_of_this_crate() {
        use std::any::type_name;
        let ours = [
            (Key::Frame, type_name::<crate::FrameMsg>()),
            (Key::Near(0), type_name::<crate::FrameMsg>()),
            (Key::Cmd(0), type_name::<crate::CmdMsg>()),
            (Key::Clock, type_name::<crate::ClockTick>()),
            (Key::WorldDrops, type_name::<crate::DropCounts>()),
            (Key::AgentDrops(0), type_name::<crate::DropCounts>()),
            (Key::MonitorDrops, type_name::<crate::DropCounts>()),
            (Key::Pose(0), type_name::<crate::Pose>()),
        ];
        for (key, ty) in ours {
            assert_eq!(ty.rsplit("::").next(), Some(key.spec().message), "{key}");
        }
        for spec in &TABLE {
            let token = spec.kind == Kind::Token;
            assert_eq!(
                spec.message.is_empty(),
                token,
                "{}: tokens carry nothing, everything else something",
                spec.pattern
            );
        }
    }

    #[test]
    fn the_docs_list_the_key_table() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/security.md");
        let readme = std::fs::read_to_string(path).unwrap();
        let (begin, end) = ("<!-- keys:begin -->\n", "<!-- keys:end -->");
        let section = readme.split_once(begin).and_then(|(_, rest)| rest.split_once(end)).map(|(s, _)| s);
        let expected = markdown_table();
        assert!(
            section == Some(expected.as_str()),
            "docs/security.md's key list (between `{}` and `{end}`) is not the key table of \
             stmr_proto::keys; paste this there:\n\n{expected}",
            begin.trim_end(),
        );
    }
}
