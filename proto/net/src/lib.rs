//! Zenoh session helpers shared by every process: one set of command-line
//! arguments turned into a `zenoh::Config` the same way everywhere.
//!
//! Defaults follow SPEC §3: multicast scouting off, explicit endpoints, clients that retry their
//! connection (so a process may start before its router, and survives a router restart).

use std::collections::BTreeMap;
use std::path::PathBuf;

use zenoh::Wait;

use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{Key, KeyError, Swarm};
use stmr_proto::{AgentId, DropCounts};

/// Default router endpoint on this machine.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";
/// How long a client waits for its router at start, by default (s).
pub const DEFAULT_CONNECT_TIMEOUT: f64 = 30.0;

/// Zenoh session role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Client,
    Peer,
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Self::Client => "client",
            Self::Peer => "peer",
            Self::Router => "router",
        }
    }
}

/// Zenoh arguments of every STMR binary.
#[derive(Debug, Clone, clap::Args)]
pub struct ZenohArgs {
    /// Endpoint(s) to connect to, e.g. `tcp/10.0.0.1:7447` [default: tcp/127.0.0.1:7447 for clients].
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint(s) to listen on (routers and peers).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Session mode.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Swarm name: every key lives under `stmr/<swarm>/`.
    #[arg(long, default_value = stmr_proto::keys::DEFAULT_SWARM)]
    pub swarm: String,
    /// A Zenoh JSON5 configuration file, applied first (TLS, access control, …).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// How long a client waits for its router before giving up (s).
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0)]
    pub connect_timeout: f64,
    /// Routers: the most messages a second that one client's link may put on each of `frame`
    /// and `cmd/*` (more are dropped at the router); 0 for no limit. A `--config` file's own
    /// `downsampling` wins.
    #[arg(long, value_name = "HZ", default_value_t = LINK_LIMIT_HZ)]
    pub link_limit: f64,
    /// The per-link limit on `frame` alone, when it differs from `link_limit` (a router the
    /// world hosts: its own frames cross no link, so any other is a stranger's).
    #[arg(skip)]
    pub frame_limit: Option<f64>,
}

/// A router the world hosts: the most frames a second any link may put. The world's own frames
/// cross no link, so whatever comes in on one is a stranger's (a flood of them fans out to every
/// agent and the monitor).
pub const WORLD_ROUTER_FRAME_HZ: f64 = 100.0;

/// A router's default per-link limit on `frame` and `cmd/*` (messages a second). One link
/// carries one agent's commands, or the world's frames: one a tick, and a lockstep tick is a
/// round trip, which takes well over the 50 µs between two messages this allows (`stmr bench`:
/// about 400 µs at N = 1 in release on a 2-core VM). A flooding client loses all but this many.
pub const LINK_LIMIT_HZ: f64 = 20_000.0;

/// The `downsampling` section of a router's configuration: on every link, at most `hz` puts a
/// second on `stmr/*/cmd/*` and `frame_hz` on `stmr/*/frame` (Zenoh keeps the time of the last
/// message let through per link and rule: a minimum interval, not a bucket).
#[must_use]
pub fn link_limits(hz: f64, frame_hz: f64) -> serde_json::Value {
    let rule = |key: Key, hz: f64| serde_json::json!({ "key_expr": Swarm::any_swarm(key), "freq": hz });
    serde_json::json!([{
        "id": "stmr-link-limit",
        "flows": ["ingress"],
        "messages": ["put"],
        "rules": [rule(Key::Frame, frame_hz), rule(Key::Cmd(0), hz)],
    }])
}

/// Why a configuration could not be built.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    #[error("zenoh configuration {file}: {reason}")]
    ConfigFile { file: String, reason: String },
    #[error("zenoh configuration key `{key}`: {reason}")]
    ConfigKey { key: String, reason: String },
    #[error(transparent)]
    Swarm(#[from] KeyError),
    #[error("{what}: {reason}")]
    Zenoh { what: String, reason: zenoh::Error },
    #[error(
        "no router answered at {endpoints} within {timeout_s} s ({reason}): is `stmr up`, `stmr router` or zenohd running there?"
    )]
    Connect { endpoints: String, timeout_s: f64, reason: String },
    #[error("could not open a {mode} session listening on {endpoints}: {reason}")]
    Listen { mode: &'static str, endpoints: String, reason: String },
    #[error("endpoint {endpoint:?} is not of the form PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447 ({reason})")]
    Endpoint { endpoint: String, reason: String },
    #[error("no world answered on {key} within {timeout:?} ({last}): is a world running, with this --swarm?")]
    NoScenario { key: String, timeout: std::time::Duration, last: String },
    #[error("{name} must be a finite number of seconds ≥ 0, got {value}")]
    Seconds { name: String, value: f64 },
}

/// Zenoh's errors, named by what was being done.
pub trait ZenohContext<T> {
    /// The error as [`NetError::Zenoh`], saying what failed (`"declaring the cmd publisher"`).
    fn context(self, what: &str) -> Result<T, NetError>;
}

impl<T> ZenohContext<T> for zenoh::Result<T> {
    fn context(self, what: &str) -> Result<T, NetError> {
        self.map_err(|reason| NetError::Zenoh { what: what.to_owned(), reason })
    }
}

fn set(config: &mut zenoh::Config, key: &str, json5: &str) -> Result<(), NetError> {
    config.insert_json5(key, json5).map_err(|e| NetError::ConfigKey { key: key.to_owned(), reason: e.to_string() })
}

/// Zenoh's error text without the source locations it appends (` at /…/file.rs:123.`).
#[must_use]
pub fn reason(e: &zenoh::Error) -> String {
    strip_locations(&e.to_string()).trim().to_owned()
}

/// `text` without the source locations Zenoh appends to its errors (` at /…/file.rs:123.`).
#[must_use]
pub fn strip_locations(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find(" at /") {
        let after = &rest[i + 4..];
        // A location is a path up to ".rs:<digits>", optionally followed by a period.
        let end = after.find(".rs:").filter(|&j| !after[..j].contains(' ')).map(|j| {
            let digits = after[j + 4..].bytes().take_while(u8::is_ascii_digit).count();
            let end = j + 4 + digits;
            if after[end..].starts_with('.') { end + 1 } else { end }
        });
        match end {
            Some(end) => {
                out.push_str(&rest[..i]);
                rest = &after[end..];
            }
            None => {
                out.push_str(&rest[..i + 4]);
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// Every endpoint must parse as Zenoh's `EndPoint` (`tcp/host:port`, `tls/…`, …).
fn check_endpoints(list: &[String]) -> Result<(), NetError> {
    for e in list {
        e.parse::<zenoh::config::EndPoint>()
            .map_err(|err| NetError::Endpoint { endpoint: e.clone(), reason: reason(&err) })?;
    }
    Ok(())
}

fn endpoints(list: &[String]) -> String {
    let quoted: Vec<String> = list.iter().map(|e| format!("{e:?}")).collect();
    format!("[{}]", quoted.join(","))
}

impl ZenohArgs {
    /// Arguments for a client of the router at `endpoint` in `swarm`.
    #[must_use]
    pub fn client(endpoint: &str, swarm: &str) -> Self {
        Self {
            connect: vec![endpoint.to_owned()],
            listen: Vec::new(),
            mode: Some(Mode::Client),
            swarm: swarm.to_owned(),
            config: None,
            connect_timeout: DEFAULT_CONNECT_TIMEOUT,
            link_limit: LINK_LIMIT_HZ,
            frame_limit: None,
        }
    }

    /// Where a client connects: `--connect`, else its configuration file's endpoints, else the
    /// default endpoint (for messages).
    #[must_use]
    pub fn endpoints(&self) -> String {
        if !self.connect.is_empty() {
            self.connect.join(", ")
        } else if let Some(file) = &self.config {
            format!("the endpoints of {}", file.display())
        } else {
            DEFAULT_ENDPOINT.to_owned()
        }
    }

    /// Open the session, saying where it connects, and saying clearly when nothing answers there
    /// within `--connect-timeout`.
    pub async fn open(&self, default_mode: Mode) -> Result<zenoh::Session, NetError> {
        let config = self.config(default_mode)?;
        let mode = self.mode.unwrap_or(default_mode);
        if mode == Mode::Client {
            tracing::info!(router = %self.endpoints(), swarm = %self.swarm, "connecting");
        }
        zenoh::open(config).await.map_err(|e| {
            if mode == Mode::Client {
                NetError::Connect { endpoints: self.endpoints(), timeout_s: self.connect_timeout, reason: reason(&e) }
            } else {
                let endpoints =
                    if self.listen.is_empty() { "its configured endpoints".to_owned() } else { self.listen.join(", ") };
                NetError::Listen { mode: mode.as_str(), endpoints, reason: reason(&e) }
            }
        })
    }

    /// The validated swarm name.
    pub fn swarm(&self) -> Result<Swarm, NetError> {
        Ok(Swarm::new(&self.swarm)?)
    }

    /// The Zenoh configuration; `default_mode` applies when `--mode` is not given.
    pub fn config(&self, default_mode: Mode) -> Result<zenoh::Config, NetError> {
        check_endpoints(&self.connect)?;
        check_endpoints(&self.listen)?;
        let mut config = match &self.config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| NetError::ConfigFile { file: path.display().to_string(), reason: e.to_string() })?,
            None => zenoh::Config::default(),
        };
        let mode = self.mode.unwrap_or(default_mode);
        set(&mut config, "mode", &format!("{:?}", mode.as_str()))?;
        set(&mut config, "scouting/multicast/enabled", "false")?;
        set(&mut config, "scouting/delay", "0")?;
        // A client without --connect connects where its configuration file says, or else to the
        // default endpoint.
        let file_connects = self.config.is_some()
            && config.get_json("connect/endpoints").is_ok_and(|j| !matches!(j.trim(), "" | "[]" | "{}"));
        let connect = if self.connect.is_empty() && mode == Mode::Client && !file_connects {
            vec![DEFAULT_ENDPOINT.to_owned()]
        } else {
            self.connect.clone()
        };
        if !connect.is_empty() {
            set(&mut config, "connect/endpoints", &endpoints(&connect))?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", &endpoints(&self.listen))?;
        }
        let file_limits = config.get_json("downsampling").is_ok_and(|j| !matches!(j.trim(), "" | "[]" | "null"));
        let frame_limit = self.frame_limit.unwrap_or(self.link_limit);
        for hz in [self.link_limit, frame_limit] {
            if !(hz.is_finite() && hz >= 0.0) {
                return Err(NetError::ConfigKey {
                    key: "--link-limit".to_owned(),
                    reason: format!("{hz} is not a rate (messages a second, 0 for none)"),
                });
            }
        }
        if mode == Mode::Router {
            // Zenoh's defaults refuse a router's 1,001st session and its 101st handshake at once:
            // a swarm of 1,000 agent processes (and its world, monitor and launcher) needs more.
            for (key, default, ours) in [
                ("transport/unicast/max_sessions", "1000", MAX_SESSIONS),
                ("transport/unicast/accept_pending", "100", ACCEPT_PENDING),
            ] {
                if config.get_json(key).is_ok_and(|j| j.trim() == default) {
                    set(&mut config, key, &ours.to_string())?;
                }
            }
        }
        if mode == Mode::Router && !file_limits && self.link_limit > 0.0 {
            set(&mut config, "downsampling", &link_limits(self.link_limit, frame_limit).to_string())?;
        }
        if mode == Mode::Client {
            // Wait for the router up to --connect-timeout at start; retry quickly after a router
            // restart.
            let ms = seconds("--connect-timeout", self.connect_timeout)?.as_millis();
            set(&mut config, "connect/timeout_ms", &ms.to_string())?;
            set(&mut config, "connect/retry", "{ period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2 }")?;
        }
        Ok(config)
    }
}

/// Zenoh's runtimes in a process that handles one message at a time (an agent): the network
/// receive and transmit, acceptor and timer runtimes handed over to the one application thread.
/// One thread that wakes once per frame, instead of a receive thread waking a transmit thread:
/// about half of an agent's CPU time and a quarter of its context switches per tick
/// (`stmr bench`, lockstep N = 20).
pub const SINGLE_THREAD_RUNTIME: &str =
    "(rx: (handover: app), acc: (handover: app), tx: (handover: app), net: (handover: app))";

/// Give this process Zenoh's runtime configuration `spec` (the `ZENOH_RUNTIME` environment
/// variable, which Zenoh reads once, at its first use) unless the user has set one: the program
/// executes itself again, same pid, arguments, standard input and output, with the variable set.
/// Call it first thing in `main`, before any thread starts. If the re-execution fails, the
/// process goes on with Zenoh's defaults.
pub fn with_zenoh_runtime(spec: &str) {
    const VAR: &str = "ZENOH_RUNTIME";
    if std::env::var_os(VAR).is_some() {
        return;
    }
    let Ok(exe) = std::env::current_exe() else { return };
    use std::os::unix::process::CommandExt as _;
    // `exec` only returns on failure.
    let err = std::process::Command::new(exe).args(std::env::args_os().skip(1)).env(VAR, spec).exec();
    eprintln!("could not set {VAR} ({err}); going on with Zenoh's default runtimes");
}

/// The sessions a router of ours accepts (Zenoh's default: 1,000), unless its configuration file
/// says otherwise: one per agent process, and a few more.
pub const MAX_SESSIONS: usize = 100_000;

/// Handshakes a router of ours accepts at once (Zenoh's default: 100): a thousand agent processes
/// started together connect within a second or two.
pub const ACCEPT_PENDING: usize = 2_000;

/// Raise this process's soft limit on open files to its hard limit, and return it: a router (the
/// world's, `stmr up`'s or `stmr router`) holds a connection per agent process, and `stmr up` a
/// few pipes per child, past the usual soft limit of 1,024 at a few hundred agents. `None` when
/// the limit cannot be read.
pub fn raise_open_files_limit() -> Option<u64> {
    use rustix::process::{Resource, getrlimit, setrlimit};
    let mut limit = getrlimit(Resource::Nofile);
    if limit.current != limit.maximum {
        limit.current = limit.maximum;
        if let Err(e) = setrlimit(Resource::Nofile, limit) {
            tracing::debug!(error = %e, "could not raise the open-files limit");
            return getrlimit(Resource::Nofile).current;
        }
    }
    // None is unlimited.
    Some(limit.current.unwrap_or(u64::MAX))
}

/// Configuration of an embedded router listening on `listen` (loopback by default).
pub fn router_config(listen: &[String]) -> Result<zenoh::Config, NetError> {
    router_config_file(listen, &[], None, LINK_LIMIT_HZ)
}

/// Configuration of a router: the Zenoh JSON5 file `file` first (TLS, access control, its own
/// listen endpoints), then `listen` when not empty, the routers to link to (`connect`: one
/// router per host, linked, for a swarm over several machines), multicast scouting off, and the
/// per-link limit `link_limit` ([`ZenohArgs::link_limit`]).
pub fn router_config_file(
    listen: &[String],
    connect: &[String],
    file: Option<&std::path::Path>,
    link_limit: f64,
) -> Result<zenoh::Config, NetError> {
    let args = ZenohArgs {
        connect: connect.to_vec(),
        listen: listen.to_vec(),
        mode: Some(Mode::Router),
        swarm: stmr_proto::keys::DEFAULT_SWARM.to_owned(),
        config: file.map(std::path::Path::to_path_buf),
        connect_timeout: DEFAULT_CONNECT_TIMEOUT,
        link_limit,
        frame_limit: None,
    };
    args.config(Mode::Router)
}

/// Resolves when the process should stop: SIGINT, SIGTERM, or — with `parent_watch` — end of
/// standard input. A launcher keeps a pipe to each child's stdin, so children stop when the
/// launcher exits, however it exits (even `kill -9`).
pub async fn shutdown_signal(parent_watch: bool) {
    let stdin_closed = async move {
        if !parent_watch {
            return std::future::pending::<()>().await;
        }
        // A detached OS thread, not tokio's stdin: tokio reads stdin on its blocking pool, and a
        // runtime does not shut down while such a read is pending.
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let spawned = std::thread::Builder::new().name("stdin-watch".into()).spawn(move || {
            use std::io::Read;
            let mut buf = [0u8; 64];
            let mut stdin = std::io::stdin();
            while matches!(stdin.read(&mut buf), Ok(n) if n > 0) {}
            let _ = tx.send(());
        });
        match spawned {
            Ok(_) => {
                let _ = rx.await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    let signal = tokio::select! {
        _ = tokio::signal::ctrl_c() => 2,
        () = terminate => 15,
        () = stdin_closed => 0,
    };
    STOPPED_BY.store(signal, std::sync::atomic::Ordering::Relaxed);
}

/// The signal [`shutdown_signal`] ended on (2 SIGINT, 15 SIGTERM), 0 for none or a closed stdin.
static STOPPED_BY: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// The conventional exit status of a process stopped by the signal [`shutdown_signal`] ended on:
/// 128 + its number (130 for Ctrl-C, 143 for SIGTERM, which a systemd unit can call a success
/// with `SuccessExitStatus=143`); `None` when no signal stopped it.
#[must_use]
pub fn signal_exit_status() -> Option<u8> {
    match STOPPED_BY.load(std::sync::atomic::Ordering::Relaxed) {
        0 => None,
        sig => Some(128 + sig),
    }
}

/// Payload bytes of a sample, copied only when Zenoh split them.
#[must_use]
pub fn payload(sample: &zenoh::sample::Sample) -> std::borrow::Cow<'_, [u8]> {
    sample.payload().to_bytes()
}

/// The default filter: `info` for STMR, `warn` for everything else.
const DEFAULT_FILTER: &str = "warn,stmr=info,stmr_agent=info,stmr_world=info,stmr_monitor=info,stmr_deploy=info,stmr_run=info,stmr_lab=info,stmr_site=info,stmr_net=info";

fn log_filter(default: &str) -> tracing_subscriber::EnvFilter {
    tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default))
}

/// Zenoh's warnings that only repeat an error which the caller returns, and says better, itself:
/// a listener it could not open, a router it could not reach in time (zenoh 1.10.2, pinned).
fn repeats_our_error(meta: &tracing::Metadata<'_>) -> bool {
    *meta.level() == tracing::Level::WARN
        && meta.target() == "zenoh::net::runtime::orchestrator"
        && matches!(meta.line(), Some(389 | 448 | 608))
}

/// A log writer that drops the source locations Zenoh appends to the errors it logs.
struct WithoutLocations<M>(M);

impl<'a, M: tracing_subscriber::fmt::MakeWriter<'a>> tracing_subscriber::fmt::MakeWriter<'a> for WithoutLocations<M> {
    type Writer = Stripped<M::Writer>;
    fn make_writer(&'a self) -> Self::Writer {
        Stripped(self.0.make_writer())
    }
}

/// See [`WithoutLocations`]: each write is one formatted log line.
struct Stripped<W>(W);

impl<W: std::io::Write> std::io::Write for Stripped<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let text = String::from_utf8_lossy(buf);
        if text.contains(".rs:") {
            self.0.write_all(strip_locations(&text).as_bytes())?;
        } else {
            self.0.write_all(buf)?;
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

fn init<W>(writer: W, ansi: bool, default: &str)
where
    W: for<'a> tracing_subscriber::fmt::MakeWriter<'a> + Send + Sync + 'static,
{
    use tracing_subscriber::Layer as _;
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(WithoutLocations(writer))
        .with_ansi(ansi)
        .with_target(false)
        .with_filter(tracing_subscriber::filter::filter_fn(|meta| !repeats_our_error(meta)));
    let _ = tracing_subscriber::registry().with(log_filter(default)).with(fmt).try_init();
}

/// Log to stderr, filtered by `RUST_LOG` (default: `info` for STMR, `warn` for everything else),
/// without Zenoh's source locations and without its warnings that repeat an error we report.
pub fn init_logging() {
    init_stderr(DEFAULT_FILTER);
}

/// [`init_logging`] through `writer` (stderr's colour rule applies: it must end on stderr);
/// `quiet` for a command whose output is a table (`stmr bench`): only warnings and errors unless
/// `RUST_LOG` says otherwise, so that no progress line lands among the rows.
pub fn init_logging_through<W>(writer: W, quiet: bool)
where
    W: for<'a> tracing_subscriber::fmt::MakeWriter<'a> + Send + Sync + 'static,
{
    init(writer, stderr_colour(), if quiet { "warn" } else { DEFAULT_FILTER });
}

/// Colour only on a terminal, and never with NO_COLOR set (https://no-color.org).
fn stderr_colour() -> bool {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

fn init_stderr(default: &str) {
    init(std::io::stderr, stderr_colour(), default);
}

/// Log without colour codes to `writer` (anything `tracing_subscriber` writes to, e.g. a closure
/// returning an `io::Write`), filtered like [`init_logging`].
pub fn init_logging_to<W>(writer: W)
where
    W: for<'a> tracing_subscriber::fmt::MakeWriter<'a> + Send + Sync + 'static,
{
    init(writer, false, DEFAULT_FILTER);
}

/// Count an inbound sample that could not be used, by key and reason, and log it at most once
/// per 5 s per kind (the counters say how many).
pub fn dropped(drops: &SharedDrops, what: &str, why: &str, detail: &dyn std::fmt::Display) {
    if drops.count(what, why) {
        tracing::warn!(what, why, %detail, "dropped an inbound sample (drops of this kind are counted, logged at most every 5 s)");
    }
}

/// Fetch the run's scenario from the world's `world/scenario` queryable, retrying until
/// `timeout` (the world may start after its agents).
pub async fn fetch_scenario(
    session: &zenoh::Session,
    swarm: &Swarm,
    timeout: std::time::Duration,
) -> Result<stmr_config::Scenario, NetError> {
    let key = swarm.read_expr(stmr_proto::keys::Key::Scenario);
    let start = tokio::time::Instant::now();
    let deadline = start + timeout;
    let mut last_error = String::from("no world answered");
    tracing::info!(swarm = %swarm, "waiting for the world's scenario (swarm {swarm})…");
    let mut told = start;
    while tokio::time::Instant::now() < deadline {
        if told.elapsed() >= std::time::Duration::from_secs(5) {
            told = tokio::time::Instant::now();
            let waited = start.elapsed().as_secs();
            tracing::info!(swarm = %swarm, "still waiting for the world on swarm {swarm} ({waited} s; is a world running, in this swarm?)");
        }
        match session.get(&key).timeout(std::time::Duration::from_millis(500)).await {
            Ok(replies) => {
                while let Ok(reply) = replies.recv_async().await {
                    match reply.result() {
                        Ok(sample) => match stmr_proto::decode::<stmr_config::Scenario>(&payload(sample)) {
                            Ok(s) => return Ok(s),
                            Err(e) => last_error = format!("bad scenario reply: {e}"),
                        },
                        Err(e) => {
                            last_error = format!("error reply: {}", String::from_utf8_lossy(&e.payload().to_bytes()))
                        }
                    }
                }
            }
            Err(e) => last_error = e.to_string(),
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    Err(NetError::NoScenario { key, timeout, last: last_error })
}

/// Declare the drop-counter queryable `key` (a `drops/…` key of `swarm` that the key table lets
/// `role` serve): every query is answered with the current counters of `drops`, as
/// [`DropCounts`] under `key` itself.
pub async fn serve_drops(
    session: &zenoh::Session,
    swarm: &Swarm,
    role: stmr_proto::keys::Role,
    key: Key,
    drops: SharedDrops,
) -> zenoh::Result<zenoh::query::Queryable<()>> {
    let full = swarm.writer_key(role, key)?;
    let reply_key = full.clone();
    session
        .declare_queryable(full)
        .callback(move |q| {
            let result = stmr_proto::encode(&DropCounts::from(&drops.snapshot()))
                .map_err(|e| e.to_string())
                .and_then(|bytes| q.reply(reply_key.as_str(), bytes).wait().map_err(|e| e.to_string()));
            if let Err(e) = result
                && drops.count("drops", "reply")
            {
                tracing::warn!(error = %e, "could not answer a drops query (further failures counted)");
            }
        })
        .await
}

/// Drop counters by process name (`world`, `monitor`, `agent/<id>`), then by `key/reason`.
pub type DropTable = BTreeMap<String, BTreeMap<String, u64>>;

/// Ask every other process of `swarm` for its drop counters (`drops/**`; this session's own
/// queryables are not asked: the caller has its own counters at hand), waiting at most `timeout`
/// for the answers. A reply that cannot be used (bad key, an agent id outside `0..agents`, an
/// undecodable or invalid payload, an error reply) is counted in `bad` as `drops/<reason>`; a
/// second reply for the same process as `drops/duplicate` (the first is kept).
pub async fn collect_drops(
    session: &zenoh::Session,
    swarm: &Swarm,
    agents: AgentId,
    timeout: std::time::Duration,
    bad: &SharedDrops,
) -> DropTable {
    let mut table = DropTable::new();
    let replies = match session
        .get(swarm.all_drops())
        .target(zenoh::query::QueryTarget::All)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .allowed_destination(zenoh::sample::Locality::Remote)
        .timeout(timeout)
        .await
    {
        Ok(r) => r,
        Err(e) => {
            if bad.count("drops", "query") {
                tracing::warn!(error = %e, "could not query the drop counters");
            }
            return table;
        }
    };
    while let Ok(reply) = replies.recv_async().await {
        let why = match reply.result() {
            Err(_) => "error-reply",
            Ok(sample) => match stmr_proto::keys::parse(sample.key_expr().as_str()) {
                Ok((s, k)) if &s == swarm => match (k, k.drops_process()) {
                    (Key::AgentDrops(id), _) if id >= agents => "unknown-agent",
                    (_, None) => "key",
                    (_, Some(process)) => match stmr_proto::decode::<DropCounts>(&payload(sample)) {
                        Err(e) => e.label(),
                        Ok(_) if table.contains_key(&process) => "duplicate",
                        Ok(c) => {
                            table.insert(process, c.to_map());
                            continue;
                        }
                    },
                },
                _ => "key",
            },
        };
        if bad.count("drops", why) {
            tracing::warn!(why, "dropped a drop-counter reply (further ones counted, logged at most every 5 s)");
        }
    }
    table
}

/// A duration from a user-given number of seconds: an error, not a panic, when it is negative,
/// not finite, or too large.
pub fn seconds(name: &str, s: f64) -> Result<std::time::Duration, NetError> {
    std::time::Duration::try_from_secs_f64(s).map_err(|_| NetError::Seconds { name: name.to_owned(), value: s })
}

pub mod docs;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_and_zenoh_errors_lose_their_source_paths() {
        let e = ZenohArgs::client("127.0.0.1:7447", "s").config(Mode::Client).unwrap_err();
        assert!(matches!(e, NetError::Endpoint { .. }), "{e}");
        assert!(e.to_string().contains("tcp/127.0.0.1:7447"), "{e}");
        assert!(!e.to_string().contains(".rs:"), "{e}");
        let z: zenoh::Error =
            "Unable to connect. Timeout! at /root/.cargo/registry/src/x/zenoh-1.10.2/src/o.rs:388.".into();
        assert_eq!(reason(&z), "Unable to connect. Timeout!");
        let z: zenoh::Error = "look at this: fine".into();
        assert_eq!(reason(&z), "look at this: fine");
    }

    #[test]
    fn client_defaults_are_explicit_and_scouting_is_off() {
        let c = ZenohArgs::client("tcp/127.0.0.1:17447", "a").config(Mode::Client).unwrap();
        let json = format!("{c}");
        assert!(json.contains("17447"), "{json}");
        assert!(ZenohArgs::client("tcp/127.0.0.1:1", "bad/name").swarm().is_err());
        assert!(router_config(&["tcp/127.0.0.1:17448".into()]).is_ok());
    }

    #[test]
    fn routers_accept_a_thousand_agents_unless_their_file_says_otherwise() {
        let r = router_config(&["tcp/127.0.0.1:0".to_owned()]).unwrap();
        assert_eq!(r.get_json("transport/unicast/max_sessions").unwrap(), MAX_SESSIONS.to_string());
        assert_eq!(r.get_json("transport/unicast/accept_pending").unwrap(), ACCEPT_PENDING.to_string());
        let dir = std::env::temp_dir().join(format!("stmr-net-sessions-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("r.json5");
        std::fs::write(&file, "{ transport: { unicast: { max_sessions: 50 } } }").unwrap();
        let r = router_config_file(&[], &[], Some(&file), LINK_LIMIT_HZ).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(r.get_json("transport/unicast/max_sessions").unwrap(), "50");
        let client = ZenohArgs::client("tcp/127.0.0.1:7447", "a").config(Mode::Client).unwrap();
        assert_eq!(client.get_json("transport/unicast/max_sessions").unwrap(), "1000");
    }

    #[test]
    fn a_config_files_endpoints_are_kept_unless_connect_is_given() {
        let dir = std::env::temp_dir().join(format!("stmr-net-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let with = dir.join("with.json5");
        std::fs::write(&with, r#"{ mode: "client", connect: { endpoints: ["tls/10.9.8.7:17449"] } }"#).unwrap();
        let without = dir.join("without.json5");
        std::fs::write(&without, r#"{ mode: "client" }"#).unwrap();
        let endpoints = |file: &std::path::Path, connect: &[&str]| {
            let mut args = ZenohArgs::client("unused", "a");
            args.connect = connect.iter().map(|s| (*s).to_owned()).collect();
            args.config = Some(file.to_path_buf());
            args.config(Mode::Client).unwrap().get_json("connect/endpoints").unwrap()
        };
        let (kept, overridden, default) =
            (endpoints(&with, &[]), endpoints(&with, &["tcp/10.1.1.1:1"]), endpoints(&without, &[]));
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(kept.contains("tls/10.9.8.7:17449"), "{kept}");
        assert!(overridden.contains("tcp/10.1.1.1:1") && !overridden.contains("10.9.8.7"), "{overridden}");
        assert!(default.contains(DEFAULT_ENDPOINT), "{default}");
        let r = router_config_file(&[], &[], Some(&std::path::PathBuf::from("/nonexistent/stmr.json5")), LINK_LIMIT_HZ);
        assert!(r.is_err());
    }
}
