//! `stmr up`: the world, the monitor and N agents as child processes around one Zenoh router on
//! a free loopback port. By default the world hosts that router, so that a frame reaches each
//! agent and its command comes back in one hop each way; [`Topology::Launcher`] embeds it in the
//! launcher instead (two hops each way), and `--connect` uses a router already running. No child
//! outlives the launcher: each child's stdin is a pipe held here (children started with
//! `--parent-watch` stop when it closes, even after `kill -9` of the launcher), and whatever is
//! still running at the end is killed.

use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

use stmr_config::Scenario;
use stmr_net::{NetError, ZenohContext, payload, router_config_file};
use stmr_proto::keys::{Key, KeyError, Role, Swarm};
use stmr_proto::{ClockTick, decode};
use stmr_site::local::LocalSecurity;
use tokio::process::{Child, Command};
use tracing::{debug, warn};

/// Why `stmr up` or `stmr router` could not run.
#[derive(Debug, thiserror::Error)]
pub enum UpError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Swarm(#[from] KeyError),
    #[error("could not open the router: {0}")]
    Router(String),
    #[error("the world could not host the router at {endpoint} ({status}): {reason} (log: {})", .log.display())]
    WorldRouter { endpoint: String, status: String, log: PathBuf, reason: String },
    #[error("serialising the scenario: {0}")]
    Scenario(String),
    #[error(
        "{agents} agent processes need about {need_mib} MiB ({AGENT_MIB} MiB each), and this machine has {available_mib} MiB available: run fewer, or spread them over machines"
    )]
    TooMany { agents: u32, need_mib: u64, available_mib: u64 },
    #[error("{} not found: build every binary first (`cargo build --release`)", .0.display())]
    NoBinary(PathBuf),
    #[error("{what} {}: {source}", .path.display())]
    Io { what: &'static str, path: PathBuf, source: std::io::Error },
    #[error("securing the run: {0}")]
    Secure(#[from] stmr_site::write::SiteError),
    #[error("--secure makes the run's own router and credentials: it cannot use --connect")]
    SecureConnect,
}

/// Where the router of a local run lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Topology {
    /// The world process is the router: frames and commands take one hop each way.
    #[default]
    World,
    /// A router embedded in the launcher, every process its client: two hops each way.
    Launcher,
}

/// What `stmr up` runs.
#[derive(Debug, Clone)]
pub struct UpOptions {
    pub scenario: Scenario,
    pub out: PathBuf,
    pub realtime: bool,
    pub swarm: String,
    /// Router port; `None` picks a free one.
    pub port: Option<u16>,
    /// Use this external router instead of embedding one.
    pub connect: Option<String>,
    /// How long to wait for that router before giving up (s).
    pub connect_timeout: f64,
    /// Where the router lives when there is no `connect`.
    pub topology: Topology,
    /// Where `stmr-world`, `stmr-agent` and `stmr-monitor` are.
    pub bin_dir: PathBuf,
    /// Start no monitor.
    pub no_monitor: bool,
    /// The monitor's dashboard on this process's terminal (its standard output inherited).
    pub dashboard: bool,
    /// The monitor serves the live view to a browser on this port.
    pub web: Option<u16>,
    /// Lockstep deadline for the world (ms); `None` keeps the world's default.
    pub deadline_ms: Option<u64>,
    /// Print the router's endpoint and how to attach a monitor (on stderr).
    pub announce: bool,
    /// Mutual TLS on loopback with a throwaway CA, one certificate per process and the key
    /// table's access control; the credentials are removed when the run ends.
    pub secure: bool,
    /// The router's per-link limit on `frame` and `cmd/*` (messages a second; 0: none).
    pub link_limit: f64,
}

/// How the run ended.
#[derive(Debug)]
pub struct UpOutcome {
    pub summary: PathBuf,
    /// Children that exited unsuccessfully: (name, status). After an interrupt, those that
    /// stopped because of it are not listed.
    pub failed: Vec<(String, String)>,
    /// Stopped by Ctrl-C or SIGTERM (of `stmr up`, or of its terminal's whole process group).
    pub interrupted: bool,
}

/// Did a child stop as an interrupted process does (SIGINT or SIGTERM, or 128 + either)?
fn stopped_by_interrupt(status: Option<ExitStatus>) -> bool {
    use std::os::unix::process::ExitStatusExt as _;
    status.is_some_and(|s| s.success() || matches!(s.code(), Some(130 | 143)) || matches!(s.signal(), Some(2 | 15)))
}

/// A free TCP port on 127.0.0.1 (the OS picks it; there is a small window before the router
/// binds it, so callers retry on conflict).
pub fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// `port`, or else a free one.
fn port_or_free(port: Option<u16>) -> Result<u16, UpError> {
    match port {
        Some(p) => Ok(p),
        None => free_port().map_err(|source| UpError::Io {
            what: "picking a free port",
            path: PathBuf::from("127.0.0.1:0"),
            source,
        }),
    }
}

/// Open an embedded router on `port` (or on a free port, retrying on conflicts).
pub async fn open_router(port: Option<u16>) -> Result<(zenoh::Session, u16), UpError> {
    open_router_with(port, None, stmr_net::LINK_LIMIT_HZ).await
}

/// [`open_router`], secured by `security` when given (TLS and the run's access control).
async fn open_router_with(
    port: Option<u16>,
    security: Option<&LocalSecurity>,
    link_limit: f64,
) -> Result<(zenoh::Session, u16), UpError> {
    let mut last = String::new();
    for _ in 0..5 {
        let p = port_or_free(port)?;
        let listen = [format!("{}/127.0.0.1:{p}", scheme(security))];
        let config =
            router_config_file(&listen, &[], security.map(LocalSecurity::router_config).as_deref(), link_limit)?;
        match zenoh::open(config).await {
            Ok(s) => return Ok((s, p)),
            Err(e) => {
                last = stmr_net::reason(&e);
                if port.is_some() {
                    break;
                }
            }
        }
    }
    Err(UpError::Router(last))
}

struct Proc {
    name: String,
    child: Child,
    /// Held apart from `child`: tokio's `Child::wait` closes a stdin it still owns.
    stdin: Option<tokio::process::ChildStdin>,
    log: PathBuf,
}

fn binary(dir: &Path, name: &str) -> Result<PathBuf, UpError> {
    let p = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    if p.is_file() { Ok(p) } else { Err(UpError::NoBinary(p)) }
}

fn spawn(name: &str, exe: &Path, args: &[String], logs: &Path) -> Result<Proc, UpError> {
    spawn_with(name, exe, args, logs, false)
}

/// [`spawn`]; with `terminal`, its standard output is this process's (a dashboard draws there,
/// and its log lines still go to its log file).
fn spawn_with(name: &str, exe: &Path, args: &[String], logs: &Path, terminal: bool) -> Result<Proc, UpError> {
    let log = logs.join(format!("{name}.log"));
    let io = |what: &'static str, path: PathBuf| move |source| UpError::Io { what, path, source };
    let file = std::fs::File::create(&log).map_err(io("creating", log.clone()))?;
    let err = file.try_clone().map_err(io("opening", log.clone()))?;
    let stdout = if terminal { Stdio::inherit() } else { Stdio::from(file) };
    let mut child = Command::new(exe)
        .args(args)
        .arg("--parent-watch")
        .stdin(Stdio::piped())
        .stdout(stdout)
        .stderr(err)
        .kill_on_drop(true)
        .spawn()
        .map_err(io("starting", exe.to_path_buf()))?;
    let stdin = child.stdin.take();
    Ok(Proc { name: name.to_owned(), child, stdin, log })
}

/// Close the child's stdin (its signal to stop), wait up to `grace`, then kill it.
async fn stop(p: &mut Proc, grace: Duration) -> Option<ExitStatus> {
    drop(p.stdin.take());
    match tokio::time::timeout(grace, p.child.wait()).await {
        Ok(Ok(s)) => Some(s),
        _ => {
            warn!(child = %p.name, "did not stop in time; killing it");
            let _ = p.child.kill().await;
            None
        }
    }
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// The memory one agent process takes from the machine, rounded up: measured by `stmr bench
/// --processes` as 1.3–2.0 MiB of proportional set size each, and 1,000 of them took about
/// 2.5 GiB of `MemAvailable` (their resident sets, 13–14 MiB each, count the shared binary and
/// libraries in every process).
pub const AGENT_MIB: u64 = 4;

/// `MemAvailable` of `/proc/meminfo` (MiB), when the system says.
fn available_mib() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kib| kib / 1024)
}

/// Refuse, before starting anything, a swarm whose processes this machine cannot hold.
pub fn check_capacity(agents: u32) -> Result<(), UpError> {
    let need_mib = u64::from(agents) * AGENT_MIB;
    match available_mib() {
        Some(available_mib) if need_mib > available_mib * 9 / 10 => {
            Err(UpError::TooMany { agents, need_mib, available_mib })
        }
        _ => Ok(()),
    }
}

/// The link protocol of a run: TLS when it is secured.
fn scheme(security: Option<&LocalSecurity>) -> &'static str {
    if security.is_some() { "tls" } else { "tcp" }
}

/// `--config FILE` of identity `cn` of a secured run; nothing for an open one.
fn config_arg(security: Option<&LocalSecurity>, cn: &str) -> Vec<String> {
    security.map_or_else(Vec::new, |s| vec!["--config".to_owned(), s.client_config(cn).display().to_string()])
}

/// A client of `endpoint` for the launcher (with its certificate, in a secured run).
fn launcher_client(opts: &UpOptions, endpoint: &str, security: Option<&LocalSecurity>) -> stmr_net::ZenohArgs {
    stmr_net::ZenohArgs {
        config: security.map(|s| s.client_config(stmr_site::tls::LAUNCHER_CN)),
        ..stmr_net::ZenohArgs::client(endpoint, &opts.swarm)
    }
}

/// Start the world as the run's router on a free loopback port (or `opts.port`) and connect the
/// launcher to it; a port taken in the meantime by someone else is retried with another.
async fn world_router(
    opts: &UpOptions,
    exe: &Path,
    args: &dyn Fn(Vec<String>) -> Vec<String>,
    logs: &Path,
    security: Option<&LocalSecurity>,
) -> Result<(zenoh::Session, String, Proc), UpError> {
    let mut attempt = 0;
    loop {
        attempt += 1;
        let port = port_or_free(opts.port)?;
        let endpoint = format!("{}/127.0.0.1:{port}", scheme(security));
        // A port someone else listens on would accept the launcher's connection and then never
        // answer it: it is refused here, before the world starts.
        if let Err(e) = std::net::TcpListener::bind(("127.0.0.1", port)) {
            if opts.port.is_some() || attempt >= 3 {
                return Err(UpError::Router(format!("{endpoint}: {e}")));
            }
            continue;
        }
        let mut net = vec![
            "--mode".to_owned(),
            "router".to_owned(),
            "--listen".to_owned(),
            endpoint.clone(),
            "--link-limit".to_owned(),
            opts.link_limit.to_string(),
        ];
        if let Some(s) = security {
            net.extend(["--config".to_owned(), s.router_config().display().to_string()]);
        }
        let mut world = spawn("world", exe, &args(net), logs)?;
        let client = launcher_client(opts, &endpoint, security);
        // A task of its own: opening a session may hold its thread while it retries, and the
        // world's early exit must still be seen.
        let mut open = tokio::spawn(async move { client.open(stmr_net::Mode::Client).await });
        let exited = tokio::select! {
            s = &mut open => match s {
                Ok(s) => return Ok((s?, endpoint, world)),
                Err(e) => return Err(UpError::Router(format!("connecting to the world's router: {e}"))),
            },
            s = world.child.wait() => s,
        };
        open.abort();
        let status = exited.map_or_else(|e| e.to_string(), |s| s.to_string());
        // The world's own last words (its error line), else the end of its log.
        let text = std::fs::read_to_string(&world.log).unwrap_or_default();
        let reason = text
            .lines()
            .rev()
            .find_map(|l| l.split_once("stmr-world: error: ").map(|(_, e)| e.to_owned()))
            .unwrap_or_else(|| tail(&world.log, 3));
        let port_taken = reason.contains("in use");
        if opts.port.is_some() || attempt >= 3 || !port_taken {
            return Err(UpError::WorldRouter { endpoint, status, reason, log: world.log });
        }
        warn!(%endpoint, %status, "the world could not host the router; trying another port");
    }
}

/// Run the swarm; `progress(tick, ticks)` is called for every clock tick the router sees.
pub async fn up(
    opts: &UpOptions,
    shutdown: impl std::future::Future<Output = ()>,
    mut progress: impl FnMut(u64, u64),
) -> Result<UpOutcome, UpError> {
    tokio::pin!(shutdown);
    check_capacity(opts.scenario.agents)?;
    let swarm = Swarm::new(&opts.swarm)?;
    if opts.secure && opts.connect.is_some() {
        return Err(UpError::SecureConnect);
    }
    // Held to the end of the run: dropping it removes the keys, whatever ends the run.
    let security = if opts.secure {
        Some(LocalSecurity::create(&std::env::temp_dir(), &swarm, opts.scenario.agents)?)
    } else {
        None
    };
    let security = security.as_ref();
    let logs = opts.out.join("logs");
    std::fs::create_dir_all(&logs).map_err(|source| UpError::Io { what: "creating", path: logs.clone(), source })?;
    let scenario_path = opts.out.join("scenario.toml");
    let text = toml::to_string(&opts.scenario).map_err(|e| UpError::Scenario(e.to_string()))?;
    std::fs::write(&scenario_path, text).map_err(|source| UpError::Io {
        what: "writing",
        path: scenario_path.clone(),
        source,
    })?;

    let world_exe = binary(&opts.bin_dir, "stmr-world")?;
    let world_args = |net: Vec<String>| {
        let mut a = net;
        a.extend([
            "--swarm".to_owned(),
            opts.swarm.clone(),
            "--scenario".to_owned(),
            scenario_path.display().to_string(),
            "--out".to_owned(),
            opts.out.display().to_string(),
        ]);
        if opts.realtime {
            a.push("--realtime".to_owned());
        }
        if let Some(ms) = opts.deadline_ms {
            a.extend(["--deadline-ms".to_owned(), ms.to_string()]);
        }
        if !opts.no_monitor {
            a.push("--wait-monitor".to_owned());
        }
        a
    };
    let connect =
        |e: &str| [vec!["--connect".to_owned(), e.to_owned()], config_arg(security, stmr_site::tls::WORLD_CN)].concat();
    let (router, endpoint, mut world) = match (&opts.connect, opts.topology) {
        (Some(e), _) => {
            let zenoh = stmr_net::ZenohArgs {
                connect_timeout: opts.connect_timeout,
                ..stmr_net::ZenohArgs::client(e, &opts.swarm)
            };
            let session = zenoh.open(stmr_net::Mode::Client).await?;
            (session, e.clone(), spawn("world", &world_exe, &world_args(connect(e)), &logs)?)
        }
        (None, Topology::Launcher) => {
            let (session, port) = open_router_with(opts.port, security, opts.link_limit).await?;
            let e = format!("{}/127.0.0.1:{port}", scheme(security));
            let world = spawn("world", &world_exe, &world_args(connect(&e)), &logs)?;
            (session, e, world)
        }
        (None, Topology::World) => world_router(opts, &world_exe, &world_args, &logs, security).await?,
    };
    debug!(%endpoint, "router up");
    if opts.announce {
        eprintln!(
            "stmr up: router at {endpoint}, swarm {}; attach a monitor with `stmr-monitor --connect {endpoint} --swarm {}{}`{}",
            opts.swarm,
            opts.swarm,
            security.map_or(String::new(), |s| format!(
                " --config {}",
                s.client_config(stmr_site::tls::MONITOR_CN).display()
            )),
            security.map_or(String::new(), |s| format!(
                " (credentials in {}, removed when the run ends)",
                s.dir().display()
            ))
        );
    }
    let common = vec!["--connect".to_owned(), endpoint.clone(), "--swarm".to_owned(), opts.swarm.clone()];
    let ticks = opts.scenario.ticks();
    let clock = router
        .declare_subscriber(swarm.reader_key(Role::Launcher, Key::Clock)?)
        .with(zenoh::handlers::RingChannel::new(64))
        .await
        .context("subscribing to the clock")?;
    let mut monitor = if opts.no_monitor {
        None
    } else {
        let mut a = [common.clone(), config_arg(security, stmr_site::tls::MONITOR_CN)].concat();
        a.extend([
            "--exit-when-done".to_owned(),
            "--out".to_owned(),
            opts.out.join("live-metrics.csv").display().to_string(),
        ]);
        if let Some(port) = opts.web {
            a.extend(["--web".to_owned(), port.to_string()]);
            if opts.announce {
                eprintln!("stmr up: the live view is at http://127.0.0.1:{port}/");
            }
        }
        Some(spawn_with("monitor", &binary(&opts.bin_dir, "stmr-monitor")?, &a, &logs, opts.dashboard)?)
    };
    let agent_exe = binary(&opts.bin_dir, "stmr-agent")?;
    let mut agents = Vec::new();
    for id in 0..opts.scenario.agents {
        let mut a = [common.clone(), config_arg(security, &stmr_site::tls::agent_cn(id))].concat();
        a.extend(["--id".to_owned(), id.to_string()]);
        agents.push(spawn(&format!("agent-{id}"), &agent_exe, &a, &logs)?);
    }

    let mut failed = Vec::new();
    let mut interrupted = false;
    let world_status = loop {
        tokio::select! {
            s = world.child.wait() => break s.ok(),
            () = &mut shutdown => {
                interrupted = true;
                // A terminal's Ctrl-C reached the world too: let it stop on its own signal (and
                // say so in its status) before its stdin is closed.
                break match tokio::time::timeout(Duration::from_secs(1), world.child.wait()).await {
                    Ok(Ok(s)) => Some(s),
                    _ => stop(&mut world, Duration::from_secs(3)).await,
                };
            }
            c = clock.recv_async() => {
                // Progress only from clocks that can be this run's (a forged one of another
                // length or beyond its end is ignored).
                if let Ok(s) = c
                    && let Ok(t) = decode::<ClockTick>(&payload(&s))
                    && t.ticks == Some(ticks)
                    && t.tick <= ticks
                {
                    progress(t.tick, ticks);
                }
            }
        }
    };
    match world_status {
        Some(s) if s.success() => {}
        other if interrupted && stopped_by_interrupt(other) => {}
        other => failed.push(("world".to_owned(), status_text(other, &world.log))),
    }
    if let Some(m) = monitor.as_mut() {
        // The monitor exits by itself on the world's `finished` clock.
        let grace = if interrupted { Duration::from_secs(1) } else { Duration::from_secs(10) };
        let status = match tokio::time::timeout(grace, m.child.wait()).await {
            Ok(Ok(s)) => Some(s),
            _ => stop(m, Duration::from_secs(2)).await,
        };
        if !(status.is_some_and(|s| s.success()) || (interrupted && stopped_by_interrupt(status))) {
            failed.push(("monitor".to_owned(), status_text(status, &m.log)));
        }
    }
    // Every agent gets its stop signal at once, then they are awaited together.
    for a in &mut agents {
        drop(a.stdin.take());
    }
    for a in &mut agents {
        let status = stop(a, Duration::from_secs(5)).await;
        if !(status.is_some_and(|s| s.success()) || (interrupted && stopped_by_interrupt(status))) {
            failed.push((a.name.clone(), status_text(status, &a.log)));
        }
    }
    drop(clock);
    router.close().await.context("closing the router")?;
    Ok(UpOutcome { summary: opts.out.join("summary.json"), failed, interrupted })
}

fn status_text(status: Option<ExitStatus>, log: &Path) -> String {
    let s = status.map_or_else(|| "killed (did not stop)".to_owned(), |s| s.to_string());
    format!("{s}; last lines of {}:\n{}", log.display(), tail(log, 5))
}

/// `stmr router`: the embedded router alone, until interrupted.
/// Host a router listening on `listen` and linked to the routers of `connect` (other hosts'),
/// configured first by the Zenoh JSON5 file `config` (TLS, access control, …; its listen
/// endpoints apply when `listen` is empty), until `shutdown`.
pub async fn router(
    listen: &[String],
    connect: &[String],
    config: Option<&std::path::Path>,
    link_limit: f64,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), UpError> {
    let listen = if listen.is_empty() && config.is_none() { &["tcp/0.0.0.0:7447".to_owned()][..] } else { listen };
    let config = router_config_file(listen, connect, config, link_limit)?;
    let endpoints = config.get_json("listen/endpoints").unwrap_or_default();
    let session = zenoh::open(config).await.map_err(|e| UpError::Router(stmr_net::reason(&e)))?;
    if connect.is_empty() {
        println!("stmr router listening on {endpoints}");
    } else {
        println!("stmr router listening on {endpoints}, linked to {}", connect.join(", "));
    }
    shutdown.await;
    Ok(session.close().await.context("closing the router")?)
}

#[cfg(test)]
mod capacity_tests {
    use super::*;

    #[test]
    fn a_swarm_the_machine_cannot_hold_is_refused_with_the_figures() {
        let available = available_mib().expect("/proc/meminfo");
        assert!(check_capacity(20).is_ok());
        let too_many = u32::try_from(available / AGENT_MIB + 1).unwrap_or(u32::MAX);
        let e = check_capacity(too_many).unwrap_err();
        assert!(matches!(e, UpError::TooMany { .. }), "{e}");
        assert!(e.to_string().contains(&format!("{too_many} agent processes")), "{e}");
    }
}
