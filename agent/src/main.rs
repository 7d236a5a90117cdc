//! `stmr-agent`: one STMR agent as its own process. It subscribes to raw pose frames only,
//! runs [`stmr_agent::Agent::decide`] (the code `stmr sim` runs), and publishes its command and
//! its attention report. On SIGINT/SIGTERM it publishes a stop command and leaves.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex, PoisonError};

use anyhow::{Context, anyhow};
use clap::Parser;
use stmr_agent::{Agent, AgentError};
use stmr_config::Scenario;
use stmr_net::{Mode, ZenohArgs, fetch_scenario, init_logging, payload, seconds, serve_drops, shutdown_signal};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::Key;
use stmr_proto::{ClockTick, PoseFrame, VelocityCommand, decode, encode};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

#[derive(Debug, Parser)]
#[command(name = "stmr-agent", version, about = "One STMR agent process")]
struct Args {
    /// This agent's id (0..N−1).
    #[arg(long)]
    id: u32,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Scenario file; without it the scenario is fetched from the world's `world/scenario`.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Override a scenario value of `--scenario` (KEY=VALUE).
    #[arg(long = "set", value_name = "KEY=VALUE", requires = "scenario")]
    set: Vec<String>,
    /// How long to wait for the world's scenario (s).
    #[arg(long, default_value_t = 60.0)]
    scenario_timeout: f64,
    /// Exit when the world announces the end of its run (for agents that a service manager
    /// restarts for the next run, as on real robots: a new run starts again at tick 0).
    #[arg(long)]
    exit_when_done: bool,
    /// Stop when standard input closes (set by `stmr up`, which holds the other end).
    #[arg(long, hide = true)]
    parent_watch: bool,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 1)]
async fn main() -> ExitCode {
    init_logging();
    let args = Args::parse();
    match run(args).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-agent: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn load_scenario(args: &Args, session: &zenoh::Session) -> anyhow::Result<Scenario> {
    if let Some(path) = &args.scenario {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        return Ok(Scenario::from_toml_with_overrides(&text, &path.display().to_string(), &args.set)?);
    }
    let swarm = args.zenoh.swarm()?;
    let timeout = seconds("--scenario-timeout", args.scenario_timeout).map_err(|e| anyhow!(e))?;
    fetch_scenario(session, &swarm, timeout).await.map_err(|e| anyhow!(e))
}

/// The agent's state and its outputs, driven from the frame callback.
struct Core {
    agent: Agent,
    last_tick: Option<u64>,
    cmd_pub: zenoh::pubsub::Publisher<'static>,
    att_pub: zenoh::pubsub::Publisher<'static>,
}

impl Core {
    /// Decide on one frame and publish (attention first: the world has both when it sees the
    /// command). Errors are (drop reason, message).
    fn decide(&mut self, frame: &PoseFrame) -> Result<(), (&'static str, String)> {
        let decision = self.agent.decide(frame).map_err(|e| {
            let why = match e {
                AgentError::MissingSelf { .. } => "missing-self",
                AgentError::Stale { .. } => "stale",
            };
            (why, e.to_string())
        })?;
        self.last_tick = Some(frame.tick);
        let att = encode(&decision.attention).map_err(|e| ("encode", e.to_string()))?;
        let cmd = encode(&decision.command).map_err(|e| ("encode", e.to_string()))?;
        self.att_pub.put(att).wait().map_err(|e| ("publish", e.to_string()))?;
        self.cmd_pub.put(cmd).wait().map_err(|e| ("publish", e.to_string()))
    }
}

async fn run(args: Args) -> anyhow::Result<()> {
    let id = args.id;
    let swarm = args.zenoh.swarm()?;
    let session =
        zenoh::open(args.zenoh.config(Mode::Client)?).await.map_err(|e| anyhow!("opening zenoh session: {e}"))?;
    let shutdown = shutdown_signal(args.parent_watch);
    tokio::pin!(shutdown);
    let scenario = tokio::select! {
        s = load_scenario(&args, &session) => s?,
        () = &mut shutdown => return Ok(()),
    };
    if id >= scenario.agents {
        anyhow::bail!("agent id {id} is outside the scenario's 0..{}", scenario.agents);
    }
    let agent = Agent::new(id, &scenario);
    let block = CongestionControl::Block;
    let cmd_pub = session
        .declare_publisher(swarm.key(Key::Cmd(id)))
        .congestion_control(block)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let att_pub = session
        .declare_publisher(swarm.key(Key::Attention(id)))
        .congestion_control(block)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    // Each frame is decided on in Zenoh's own callback: decode, decide, publish, with no hop to
    // another thread. Garbage is counted and dropped there and can never delay a real frame. The
    // lock is only ever contended by the final stop command.
    let drops = SharedDrops::default();
    let core = Arc::new(Mutex::new(Core { agent, last_tick: None, cmd_pub, att_pub }));
    let (d, c) = (drops.clone(), core.clone());
    let frames = session
        .declare_subscriber(swarm.key(Key::Frame))
        .callback(move |s| {
            let frame = match decode::<PoseFrame>(&payload(&s)) {
                Ok(f) => f,
                Err(e) => {
                    if d.count("frame", e.label()) {
                        warn!(agent = id, error = %e, "dropped a frame (further drops counted, logged at most every 5 s)");
                    }
                    return;
                }
            };
            let mut core = c.lock().unwrap_or_else(PoisonError::into_inner);
            if let Err((why, e)) = core.decide(&frame)
                && d.count("frame", why)
            {
                warn!(agent = id, error = %e, "ignored a frame (further cases counted, logged at most every 5 s)");
            }
        })
        .await
        .map_err(|e| anyhow!("subscribing to frames: {e}"))?;
    // Its drop counters, for the world's summary and the monitor.
    let drops_q = serve_drops(&session, &swarm, Key::AgentDrops(id), drops.clone())
        .await
        .map_err(|e| anyhow!("declaring the drops queryable: {e}"))?;
    // Presence is announced only once the agent can hear frames: the world starts (or waits for
    // it) as soon as the token appears, and the declarations reach the router in this order.
    let token = session
        .liveliness()
        .declare_token(swarm.key(Key::AliveAgent(id)))
        .await
        .map_err(|e| anyhow!("liveliness: {e}"))?;
    // With --exit-when-done, the world's last clock message ends the agent too.
    let done = std::sync::Arc::new(tokio::sync::Notify::new());
    let _clock = if args.exit_when_done {
        let n = done.clone();
        let sub = session
            .declare_subscriber(swarm.key(Key::Clock))
            .callback(move |s| {
                if decode::<ClockTick>(&payload(&s)).is_ok_and(|c| c.finished) {
                    n.notify_one();
                }
            })
            .await
            .map_err(|e| anyhow!("subscribing to the clock: {e}"))?;
        Some(sub)
    } else {
        None
    };
    info!(agent = id, scenario = %scenario.name, "agent ready");
    tokio::select! {
        () = &mut shutdown => {}
        () = done.notified() => info!(agent = id, "the world finished its run"),
    }
    drop(frames);
    drop(drops_q);
    {
        let core = core.lock().unwrap_or_else(PoisonError::into_inner);
        let stop = VelocityCommand::stop(id, core.last_tick.map_or(0, |t| t + 1));
        if let Err(e) = core.cmd_pub.put(encode(&stop)?).wait() {
            warn!(agent = id, error = %e, "could not publish the stop command");
        }
    }
    info!(agent = id, drops = drops.snapshot().total(), "agent leaving");
    drop(token);
    session.close().await.map_err(|e| anyhow!("closing session: {e}"))?;
    Ok(())
}
