//! A whole swarm in one process for the tests: an embedded router on its own port, and the
//! world, the monitor and the agents as tasks, each with its own Zenoh session (the runtime
//! libraries' loops, as the binaries run them).
#![allow(dead_code)] // each test binary uses its own part of it

use std::path::Path;
use std::time::Duration;

use stmr_agent::runtime::{self as agent, ScenarioSource};
use stmr_config::Scenario;
use stmr_monitor::live::{self, Display};
use stmr_net::{Mode, ZenohArgs, router_config_file};
use stmr_proto::keys::Swarm;
use stmr_rundir::Summary;
use stmr_tests::free_port;
use stmr_world::runtime::{self as world, Clock};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

pub fn scenario(name: &str, overrides: &[&str]) -> Scenario {
    let (_, text) = stmr_config::builtin::BUILTIN.iter().find(|(n, _)| *n == name).unwrap();
    let overrides: Vec<String> = overrides.iter().map(|s| (*s).to_owned()).collect();
    Scenario::from_toml_with_overrides(text, name, &overrides).unwrap()
}

/// A swarm's network: an embedded router on its own port, and clients of it.
pub struct Net {
    pub endpoint: String,
    _router: zenoh::Session,
    pub swarm: Swarm,
}

impl Net {
    pub async fn new() -> Self {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        // No per-link limit: these tests are about what each process makes of each message (a
        // forger's burst would be thinned at the router); tests/link_limit.rs tests the limit.
        let config = router_config_file(std::slice::from_ref(&endpoint), &[], None, 0.0).unwrap();
        let router = zenoh::open(config).await.unwrap();
        Self { endpoint, _router: router, swarm: Swarm::default() }
    }

    pub async fn session(&self) -> zenoh::Session {
        zenoh::open(ZenohArgs::client(&self.endpoint, "default").config(Mode::Client).unwrap()).await.unwrap()
    }
}

/// A task with its own session, stopped by dropping (or sending on) its `stop`.
pub struct Running<T> {
    pub stop: Option<oneshot::Sender<()>>,
    pub task: JoinHandle<T>,
}

impl<T> Running<T> {
    pub async fn stop(mut self) -> T {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        self.task.await.unwrap()
    }

    pub async fn join(self) -> T {
        self.task.await.unwrap()
    }
}

pub fn stopper() -> (oneshot::Sender<()>, impl Future<Output = ()>) {
    let (tx, rx) = oneshot::channel::<()>();
    (tx, async move {
        let _ = rx.await;
    })
}

pub async fn start_agent(net: &Net, id: u32) -> Running<agent::Ended> {
    start_agent_from(net, id, ScenarioSource::FromWorld(Duration::from_secs(30))).await
}

pub async fn start_agent_from(net: &Net, id: u32, scenario: ScenarioSource) -> Running<agent::Ended> {
    let session = net.session().await;
    let (stop, shutdown) = stopper();
    let options = agent::Options { id, swarm: net.swarm.clone(), scenario, exit_when_done: false, whole_frame: false };
    let task = tokio::spawn(async move {
        let r = agent::run(&session, options, shutdown).await.unwrap();
        session.close().await.unwrap();
        r
    });
    Running { stop: Some(stop), task }
}

/// An agent with its scenario given (no world needed).
pub async fn start_agent_with(net: &Net, id: u32, s: &Scenario) -> Running<agent::Ended> {
    start_agent_from(net, id, ScenarioSource::Given(Box::new(s.clone()))).await
}

pub async fn start_world(net: &Net, scenario: &Scenario, out: &Path, clock: Clock) -> Running<Result<Summary, String>> {
    start_world_waiting(net, scenario, out, clock, true).await
}

pub async fn start_world_waiting(
    net: &Net,
    scenario: &Scenario,
    out: &Path,
    clock: Clock,
    wait_monitor: bool,
) -> Running<Result<Summary, String>> {
    let session = net.session().await;
    let (stop, shutdown) = stopper();
    let options = world::Options {
        swarm: net.swarm.clone(),
        scenario: scenario.clone(),
        out: out.to_path_buf(),
        clock,
        start_timeout: Duration::from_secs(60),
        wait_monitor,
    };
    let task = tokio::spawn(async move {
        let r = world::run(&session, options, shutdown).await.map_err(|e| e.to_string());
        session.close().await.unwrap();
        r
    });
    Running { stop: Some(stop), task }
}

pub async fn start_monitor(net: &Net) -> Running<live::Outcome> {
    let session = net.session().await;
    let (stop, shutdown) = stopper();
    let options = live::Options {
        swarm: net.swarm.clone(),
        scenario_timeout: Duration::from_secs(30),
        once: false,
        exit_when_done: true,
        display: Display::Quiet,
        rows: live::Rows::Keep,
        on_tick: None,
    };
    let task = tokio::spawn(async move {
        let r = live::run(&session, options, shutdown).await.unwrap().expect("the monitor got the scenario");
        session.close().await.unwrap();
        r
    });
    Running { stop: Some(stop), task }
}

/// A whole swarm on `net`: a monitor, the world (which waits for it) and every agent.
pub struct LocalSwarm {
    pub monitor: Running<live::Outcome>,
    pub world: Running<Result<Summary, String>>,
    pub agents: Vec<Option<Running<agent::Ended>>>,
}

impl LocalSwarm {
    pub async fn start(net: &Net, s: &Scenario, out: &Path, clock: Clock) -> Self {
        let monitor = start_monitor(net).await;
        let world = start_world(net, s, out, clock).await;
        let mut agents = Vec::new();
        for id in 0..s.agents {
            agents.push(Some(start_agent(net, id).await));
        }
        Self { monitor, world, agents }
    }

    /// Wait for the run's end; then stop the agents. The world's result and what the monitor saw.
    pub async fn finish(self) -> (Result<Summary, String>, live::Outcome) {
        let summary = self.world.join().await;
        let seen = self.monitor.join().await;
        for a in self.agents.into_iter().flatten() {
            assert_eq!(a.stop().await, agent::Ended::Shutdown);
        }
        (summary, seen)
    }
}

/// A forger who listens first, on a session of its own: every frame of tick `from..=to` it hears,
/// it answers for agents 0–2 with that tick, the run's id and (`v`, `omega`); it stops after
/// tick `to` (or 3 s of silence). Returns the session (close it after the run) and how many
/// commands it forged.
pub async fn forge_commands(net: &Net, from: u64, to: u64, v: f64, omega: f64) -> (zenoh::Session, u64) {
    use stmr_proto::keys::Key;
    use stmr_proto::{CmdMsg, FrameMsg, VelocityCommand, decode, encode};
    let hostile = net.session().await;
    let frames = hostile.declare_subscriber(net.swarm.key(Key::Frame)).await.unwrap();
    let mut forged = 0u64;
    while let Ok(Ok(sample)) = tokio::time::timeout(Duration::from_secs(3), frames.recv_async()).await {
        let Ok(heard) = decode::<FrameMsg>(&sample.payload().to_bytes()) else { continue };
        let tick = heard.frame.tick;
        if (from..=to).contains(&tick) {
            for agent in 0..3 {
                let msg =
                    CmdMsg { run: heard.run, command: VelocityCommand { agent, tick, v, omega }, attention: None };
                hostile.put(net.swarm.key(Key::Cmd(agent)), encode(&msg).unwrap()).await.unwrap();
                forged += 1;
            }
        }
        if tick >= to {
            break;
        }
    }
    drop(frames);
    (hostile, forged)
}
