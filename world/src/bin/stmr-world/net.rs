//! The world's Zenoh side: everything that arrives (commands, attention reports, presence) is
//! decoded in short non-blocking callbacks and handed to the run loop through one channel;
//! anything malformed is counted and dropped there.

use std::time::Instant;

use stmr_config::Scenario;
use stmr_net::{payload, serve_drops};
use stmr_proto::drops::SharedDrops;
use stmr_proto::keys::{self, Key, Swarm};
use stmr_proto::{AgentId, AttentionReport, Message, VelocityCommand, decode, encode};
use tokio::sync::mpsc::UnboundedSender;
use tracing::warn;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

/// Something the run loop must handle.
#[derive(Debug)]
pub enum Inbound {
    Cmd { cmd: VelocityCommand, at: Instant },
    Attention(AttentionReport),
    Agent { agent: AgentId, up: bool },
    Monitor { up: bool },
}

/// Count a drop and log it, at most once per 5 s per kind.
pub fn dropped(drops: &SharedDrops, what: &str, why: &str, detail: &dyn std::fmt::Display) {
    if drops.count(what, why) {
        warn!(what, why, %detail, "dropped an inbound sample (drops of this kind are counted, logged at most every 5 s)");
    }
}

/// Decode an agent-keyed sample (`cmd/<id>`, `attention/<id>`): the key must parse, the id must
/// be one of the scenario's, and the message must name the same agent as its key.
fn keyed<M: Message>(
    sample: &Sample,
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
    let msg: M = decode(&payload(sample)).map_err(|e| (e.label(), format!("{key}: {e}")))?;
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
    _attention: zenoh::pubsub::Subscriber<()>,
    _agents: zenoh::pubsub::Subscriber<()>,
    _monitor: zenoh::pubsub::Subscriber<()>,
    _scenario: zenoh::query::Queryable<()>,
    _drops: zenoh::query::Queryable<()>,
}

pub async fn declare(
    session: &Session,
    swarm: &Swarm,
    scenario: &Scenario,
    tx: &UnboundedSender<Inbound>,
    drops: &SharedDrops,
) -> anyhow::Result<Inputs> {
    let n = scenario.agents;
    let err = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");

    let (t, d) = (tx.clone(), drops.clone());
    let cmd = session
        .declare_subscriber(swarm.wildcard(Key::Cmd(0)))
        .callback(move |s| {
            let at = Instant::now();
            match keyed::<VelocityCommand>(&s, n, |k| if let Key::Cmd(i) = k { Some(i) } else { None }, |m| m.agent) {
                Ok(cmd) => {
                    let _ = t.send(Inbound::Cmd { cmd, at });
                }
                Err((why, detail)) => dropped(&d, "cmd", why, &detail),
            }
        })
        .await
        .map_err(err)?;

    let (t, d) = (tx.clone(), drops.clone());
    let attention = session
        .declare_subscriber(swarm.wildcard(Key::Attention(0)))
        .callback(move |s| {
            match keyed::<AttentionReport>(
                &s,
                n,
                |k| if let Key::Attention(i) = k { Some(i) } else { None },
                |m| m.agent,
            ) {
                Ok(a) if a.edges.iter().any(|e| e.neighbour >= n) => {
                    dropped(&d, "attention", "unknown-neighbour", &format!("agent {}", a.agent));
                }
                Ok(a) => {
                    let _ = t.send(Inbound::Attention(a));
                }
                Err((why, detail)) => dropped(&d, "attention", why, &detail),
            }
        })
        .await
        .map_err(err)?;

    let (t, d) = (tx.clone(), drops.clone());
    let agents = session
        .liveliness()
        .declare_subscriber(swarm.wildcard(Key::AliveAgent(0)))
        .history(true)
        .callback(move |s| {
            let key = s.key_expr().as_str();
            match keys::parse(key) {
                Ok((_, Key::AliveAgent(agent))) if agent < n => {
                    let _ = t.send(Inbound::Agent { agent, up: s.kind() == SampleKind::Put });
                }
                _ => dropped(&d, "alive", "unknown-agent", &key),
            }
        })
        .await
        .map_err(err)?;

    let t = tx.clone();
    let monitor = session
        .liveliness()
        .declare_subscriber(swarm.key(Key::AliveMonitor))
        .history(true)
        .callback(move |s| {
            let _ = t.send(Inbound::Monitor { up: s.kind() == SampleKind::Put });
        })
        .await
        .map_err(err)?;

    let bytes = encode(scenario)?;
    let key = swarm.key(Key::Scenario);
    let scenario_q = session
        .declare_queryable(&key)
        .callback(move |q| {
            if let Err(e) = q.reply(q.key_expr().clone(), bytes.clone()).wait() {
                warn!(error = %e, "could not answer a scenario query");
            }
        })
        .await
        .map_err(err)?;

    let drops_q = serve_drops(session, swarm, Key::WorldDrops, drops.clone()).await.map_err(err)?;

    Ok(Inputs {
        _cmd: cmd,
        _attention: attention,
        _agents: agents,
        _monitor: monitor,
        _scenario: scenario_q,
        _drops: drops_q,
    })
}

/// A Zenoh client of a fleet's site: the fleet's router and swarm, unless `--connect` names
/// another endpoint; `--config` (TLS, access control) applied first.
pub fn fleet_client(
    fleet: &stmr_config::fleet::Fleet,
    connect: Option<&str>,
    config: Option<&std::path::Path>,
) -> stmr_net::ZenohArgs {
    stmr_net::ZenohArgs {
        connect: vec![connect.map_or_else(|| fleet.router.clone(), str::to_owned)],
        listen: Vec::new(),
        mode: Some(stmr_net::Mode::Client),
        swarm: fleet.swarm.clone(),
        config: config.map(std::path::Path::to_path_buf),
    }
}
