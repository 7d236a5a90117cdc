//! The world's Zenoh side: everything that arrives (commands with their attention reports,
//! presence, and
//! the robots' odometry for the relay) is decoded in short non-blocking callbacks and handed to
//! the run loop through one channel; anything malformed is counted and dropped there.

use std::time::Instant;

use stmr_config::Scenario;
use stmr_config::fleet::Fleet;
use stmr_net::{NetError, ZenohArgs, ZenohContext, payload, serve_drops};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{self, Key, Role, Swarm};
use stmr_proto::{AgentId, AttentionReport, CmdMsg, FrameMsg, Message, RunId, VelocityCommand, decode, encode};
use stmr_ros2::{Odometry, decode_cdr};
use tokio::sync::mpsc::Sender;
use tracing::warn;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use super::conflicts::Published;

/// Something the run loop must handle.
#[derive(Debug)]
pub enum Inbound {
    /// An agent's command of this run, with its attention report (none on a parting stop).
    Cmd {
        cmd: VelocityCommand,
        attention: Option<AttentionReport>,
        at: Instant,
        /// As it arrived: two different messages for one agent and tick are a conflict.
        bytes: Box<[u8]>,
    },
    /// A frame of this run, of tick `tick`, that the world did not publish.
    ForgedFrame {
        tick: u64,
    },
    Agent {
        agent: AgentId,
        up: bool,
    },
    Monitor {
        up: bool,
    },
    /// A robot's odometry (the relay), by its index in the fleet.
    Odometry {
        robot: usize,
        odom: Box<Odometry>,
        at: Instant,
    },
}

pub use stmr_net::dropped;

/// How many inbound messages may wait for the run loop: sixteen ticks' worth of every agent's
/// command and report, and room for presence changes. Legitimate traffic is taken every tick and
/// never comes near it; a flood fills it, and what does not fit is counted and dropped, so the
/// world's memory is bounded by the run's own N, never by its input.
#[must_use]
pub fn capacity(agents: u32) -> usize {
    32 * agents as usize + 1024
}

/// Hand `msg` to the run loop without ever blocking Zenoh's thread: a full queue drops it
/// (counted as `overflow` under `key`); a closed one means the run is over.
fn hand_over(tx: &Sender<Inbound>, drops: &SharedDrops, key: &'static str, msg: Inbound) {
    if let Err(tokio::sync::mpsc::error::TrySendError::Full(_)) = tx.try_send(msg) {
        dropped(drops, key, "overflow", &"the world's inbound queue is full");
    }
}

/// Decode an agent-keyed sample (`cmd/<id>`): the key must parse, the id must
/// be one of the scenario's, and the message must name the same agent as its key.
fn keyed<M: Message>(
    sample: &Sample,
    bytes: &[u8],
    n: u32,
    family: fn(Key) -> Option<AgentId>,
    agent_of: fn(&M) -> AgentId,
) -> Result<M, (&'static str, String)> {
    let key = sample.key_expr().as_str();
    let (_, k) = keys::parse(key).map_err(|e| ("key", e.to_string()))?;
    let id = family(k).ok_or_else(|| ("key", key.to_owned()))?;
    if id >= n {
        return Err(("unknown-agent", key.to_owned()));
    }
    let msg: M = decode(bytes).map_err(|e| (e.label(), format!("{key}: {e}")))?;
    if agent_of(&msg) != id {
        return Err(("id-mismatch", format!("{key} carries agent {}", agent_of(&msg))));
    }
    Ok(msg)
}

/// Subscriptions, liveliness and the scenario queryable of one run. Dropping it undeclares
/// everything.
#[derive(Debug)]
pub struct Inputs {
    _cmd: zenoh::pubsub::Subscriber<()>,
    _frames: zenoh::pubsub::Subscriber<()>,
    _near: Option<zenoh::pubsub::Subscriber<()>>,
    _agents: zenoh::pubsub::Subscriber<()>,
    _monitor: zenoh::pubsub::Subscriber<()>,
    _scenario: zenoh::query::Queryable<()>,
    _drops: zenoh::query::Queryable<()>,
    _odometry: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// Declare everything the world hears in its run `run` (and, with a `fleet`, every robot's
/// odometry), feeding `tx`; malformed samples, and commands of other runs, are counted in `drops`.
/// Frames on its own key that are not among `published` are someone else's.
#[allow(clippy::too_many_arguments)]
pub async fn declare(
    session: &Session,
    run: RunId,
    published: &Published,
    swarm: &Swarm,
    scenario: &Scenario,
    fleet: Option<&Fleet>,
    tx: &Sender<Inbound>,
    drops: &SharedDrops,
) -> Result<Inputs, NetError> {
    let n = scenario.agents;
    let max_cmd = stmr_proto::max_cmd_len(n);

    let (t, d) = (tx.clone(), drops.clone());
    let cmd = session
        .declare_subscriber(swarm.reader_key(Role::World, Key::Cmd(0))?)
        .callback(move |s| {
            let at = Instant::now();
            // Longer than any command of this run can be: not even decoded.
            if s.payload().len() > max_cmd {
                return dropped(&d, "cmd", "too-large", &format!("{} bytes on {}", s.payload().len(), s.key_expr()));
            }
            let family = |k| if let Key::Cmd(i) = k { Some(i) } else { None };
            let bytes = payload(&s);
            let m = match keyed::<CmdMsg>(&s, &bytes, n, family, |m| m.command.agent) {
                Ok(m) => m,
                Err((why, detail)) => return dropped(&d, "cmd", why, &detail),
            };
            let agent = m.command.agent;
            if let Some(Err(why)) = m.attention.as_ref().map(|a| a.check(n)) {
                return dropped(&d, "cmd", why, &format!("agent {agent}"));
            }
            if m.run != run {
                return dropped(&d, "cmd", "other-run", &format!("agent {agent}: run {:x}, this is {run:x}", m.run));
            }
            let bytes = bytes.into_owned().into_boxed_slice();
            hand_over(&t, &d, "cmd", Inbound::Cmd { cmd: m.command, attention: m.attention, at, bytes });
        })
        .await
        .context("declaring the world's inputs")?;

    // Its own frame key: the world is the only writer of frames, so a frame of this run that it
    // did not publish, at a tick agents would take, is forged. Garbage, other runs' frames and
    // implausible ticks are the agents' to count (and harmless).
    let max_frame = stmr_proto::max_frame_len(n);
    let ahead = stmr_proto::ticks::frame_window(scenario.dt);
    let forged = |t: Sender<Inbound>, d: SharedDrops, p: Published| {
        move |s: Sample| {
            let bytes = payload(&s);
            if bytes.len() > max_frame || p.contains(&bytes) {
                return;
            }
            if let Ok(f) = decode::<FrameMsg>(&bytes)
                && f.run == run
                && p.within_reach(f.frame.tick, ahead)
            {
                hand_over(&t, &d, "frame", Inbound::ForgedFrame { tick: f.frame.tick });
            }
        }
    };
    let frames = session
        .declare_subscriber(swarm.reader_key(Role::World, Key::Frame)?)
        .callback(forged(tx.clone(), drops.clone(), published.clone()))
        .await
        .context("declaring the world's inputs")?;
    // The agents' near frames likewise, from other processes only: the world's own are a
    // thousand a tick at N = 1,000, and it knows them.
    let near = match scenario.sensing.near_frames() {
        Some(_) => Some(
            session
                .declare_subscriber(swarm.reader_key(Role::World, Key::Near(0))?)
                .allowed_origin(zenoh::sample::Locality::Remote)
                .callback(forged(tx.clone(), drops.clone(), published.clone()))
                .await
                .context("declaring the world's inputs")?,
        ),
        None => None,
    };

    let (t, d) = (tx.clone(), drops.clone());
    let agents = session
        .liveliness()
        .declare_subscriber(swarm.reader_key(Role::World, Key::AliveAgent(0))?)
        .history(true)
        .callback(move |s| {
            let key = s.key_expr().as_str();
            match keys::parse(key) {
                Ok((_, Key::AliveAgent(agent))) if agent < n => {
                    hand_over(&t, &d, "alive", Inbound::Agent { agent, up: s.kind() == SampleKind::Put });
                }
                _ => dropped(&d, "alive", "unknown-agent", &key),
            }
        })
        .await
        .context("declaring the world's inputs")?;

    let (t, d) = (tx.clone(), drops.clone());
    let monitor = session
        .liveliness()
        .declare_subscriber(swarm.reader_key(Role::World, Key::AliveMonitor)?)
        .history(true)
        .callback(move |s| hand_over(&t, &d, "alive", Inbound::Monitor { up: s.kind() == SampleKind::Put }))
        .await
        .context("declaring the world's inputs")?;

    let bytes =
        encode(scenario).map_err(|e| NetError::Zenoh { what: "encoding the scenario".into(), reason: e.into() })?;
    let key = swarm.writer_key(Role::World, Key::Scenario)?;
    let scenario_q = session
        .declare_queryable(&key)
        .callback(move |q| {
            if let Err(e) = q.reply(q.key_expr().clone(), bytes.clone()).wait() {
                warn!(error = %e, "could not answer a scenario query");
            }
        })
        .await
        .context("declaring the world's inputs")?;

    let drops_q = serve_drops(session, swarm, Role::World, Key::WorldDrops, drops.clone())
        .await
        .context("declaring the world's inputs")?;
    let odometry = match fleet {
        Some(f) => subscribe_odometry(session, f, tx, drops).await?,
        None => Vec::new(),
    };

    Ok(Inputs {
        _cmd: cmd,
        _frames: frames,
        _near: near,
        _agents: agents,
        _monitor: monitor,
        _scenario: scenario_q,
        _drops: drops_q,
        _odometry: odometry,
    })
}

/// Every robot's odometry, decoded and routed to its robot by key.
async fn subscribe_odometry(
    session: &Session,
    fleet: &Fleet,
    tx: &Sender<Inbound>,
    drops: &SharedDrops,
) -> Result<Vec<zenoh::pubsub::Subscriber<()>>, NetError> {
    let routes = crate::odometry::OdomRoutes::new(fleet);
    let mut subs = Vec::new();
    for expr in crate::odometry::OdomRoutes::subscriptions(fleet) {
        let (t, d, r) = (tx.clone(), drops.clone(), routes.clone());
        let sub = session
            .declare_subscriber(&expr)
            .callback(move |s| {
                let at = Instant::now();
                let key = s.key_expr().as_str();
                let Some(robot) = r.robot(key) else {
                    dropped(&d, "odom", "unknown-namespace", &key);
                    return;
                };
                match decode_cdr::<Odometry>(&payload(&s)) {
                    Ok(odom) => hand_over(&t, &d, "odom", Inbound::Odometry { robot, odom: Box::new(odom), at }),
                    Err(e) => dropped(&d, "odom", e.label(), &format!("{key}: {e}")),
                }
            })
            .await
            .context(&format!("subscribing to {expr}"))?;
        subs.push(sub);
    }
    Ok(subs)
}

/// A Zenoh client of a fleet's site: the fleet's router and swarm, unless `--connect` names
/// another endpoint; `--config` (TLS, access control) applied first.
#[must_use]
pub fn fleet_client(fleet: &Fleet, connect: Option<&str>, config: Option<&std::path::Path>) -> ZenohArgs {
    ZenohArgs {
        connect: vec![connect.map_or_else(|| fleet.router.clone(), str::to_owned)],
        listen: Vec::new(),
        mode: Some(stmr_net::Mode::Client),
        swarm: fleet.swarm.clone(),
        config: config.map(std::path::Path::to_path_buf),
        connect_timeout: stmr_net::DEFAULT_CONNECT_TIMEOUT,
        link_limit: stmr_net::LINK_LIMIT_HZ,
        frame_limit: None,
    }
}
