//! `stmr up --secure`: a local run that strangers cannot join. The run makes a throwaway CA and
//! one certificate per process, runs over mutual TLS on loopback under the key table's access
//! control, and removes the keys when it ends. Outsiders try to join it for real while it runs:
//! without certificates, with another CA's, and with one of its own agents' certificates to put
//! what only the world or another agent may put. The run's own forgery detection is the judge: a
//! forged frame or command that got through would fail its health.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::time::Duration;

use stmr_proto::keys::{Key, Swarm};
use stmr_proto::{CmdMsg, FrameMsg, PoseFrame, VelocityCommand, decode, encode};
use stmr_tests::{Reaped, serial, summary, wait_until};

/// A client of `endpoint`, with the TLS section of `file` (a run's client configuration).
fn client(endpoint: &str, file: Option<&Path>) -> zenoh::Config {
    let mut c = file.map_or_else(zenoh::Config::default, |f| zenoh::Config::from_file(f).unwrap());
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    // A refused link is refused at once; the run goes on meanwhile.
    c.insert_json5("connect/timeout_ms", "1500").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    c
}

/// The endpoint and the credentials directory `stmr up --secure` announces.
fn announced(log: &Path) -> Option<(String, PathBuf)> {
    let text = std::fs::read_to_string(log).ok()?;
    let line = text.lines().find(|l| l.starts_with("stmr up: router at "))?;
    let endpoint = line.strip_prefix("stmr up: router at ")?.split(',').next()?.to_owned();
    let dir = line.split("credentials in ").nth(1)?.split(',').next()?;
    Some((endpoint, PathBuf::from(dir)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[allow(clippy::await_holding_lock)] // the guard serialises whole tests: nothing in this runtime takes it
async fn a_secure_run_refuses_strangers_and_its_agents_may_put_only_their_own_commands() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let log = tmp.path().join("up.log");
    let args = ["up", "turtlebot-5", "--set", "duration=15", "--realtime", "--secure", "--out", out.to_str().unwrap()];
    let mut up = Reaped::spawn("stmr", &args, Some(&log));
    assert!(
        wait_until(Duration::from_secs(60), || announced(&log).is_some()),
        "{}",
        std::fs::read_to_string(&log).unwrap()
    );
    let (endpoint, dir) = announced(&log).unwrap();
    assert!(endpoint.starts_with("tls/127.0.0.1:"), "{endpoint}");
    assert!(dir.join("agent-0-key.pem").is_file(), "{}", dir.display());

    // Agent 0's own identity joins, hears a frame, and forges the next frame and agent 1's
    // command of this tick: the router drops both (a forgery that arrived would fail the run).
    let agent0 = zenoh::open(client(&endpoint, Some(&dir.join("zenoh-agent-0.json5")))).await.expect("agent 0 joins");
    let swarm = Swarm::default();
    let frames = agent0.declare_subscriber(swarm.key(Key::Frame)).await.unwrap();
    let heard: FrameMsg = loop {
        let s = tokio::time::timeout(Duration::from_secs(30), frames.recv_async()).await.unwrap().unwrap();
        if let Ok(f) = decode::<FrameMsg>(&s.payload().to_bytes())
            && f.frame.tick > 20
        {
            break f;
        }
    };
    for k in 1..=20 {
        let mut frame: PoseFrame = heard.frame.clone();
        frame.tick += k;
        frame.poses.iter_mut().for_each(|p| p.x += 5.0);
        agent0.put(swarm.key(Key::Frame), encode(&FrameMsg { run: heard.run, frame }).unwrap()).await.unwrap();
        let command = VelocityCommand { agent: 1, tick: heard.frame.tick + k, v: 0.05, omega: 0.5 };
        let cmd = CmdMsg { run: heard.run, command, attention: None };
        agent0.put(swarm.key(Key::Cmd(1)), encode(&cmd).unwrap()).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    drop(frames);
    agent0.close().await.unwrap();

    // No certificate, plain TCP, and a certificate of another CA (CN `agent-1`, even) from a
    // client that trusts this run's router: none can open a link.
    let plain = endpoint.replacen("tls/", "tcp/", 1);
    assert!(zenoh::open(client(&plain, None)).await.is_err(), "a plain TCP client joined");
    let ca_only = tmp.path().join("ca-only.json5");
    let ca = dir.join("ca.pem");
    std::fs::write(&ca_only, format!("{{ transport: {{ link: {{ tls: {{ root_ca_certificate: {ca:?} }} }} }} }}"))
        .unwrap();
    assert!(zenoh::open(client(&endpoint, Some(&ca_only))).await.is_err(), "a client without a certificate joined");
    let other = stmr_site::local::LocalSecurity::create(tmp.path(), &Swarm::default(), 2).unwrap();
    let stranger = tmp.path().join("stranger.json5");
    let text = std::fs::read_to_string(other.client_config("agent-1")).unwrap();
    std::fs::write(
        &stranger,
        text.replace(&other.dir().join("ca.pem").display().to_string(), &ca.display().to_string()),
    )
    .unwrap();
    assert!(zenoh::open(client(&endpoint, Some(&stranger))).await.is_err(), "another CA's agent joined");

    let status = up.wait_for(Duration::from_secs(120));
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(status.is_some_and(|s| s.success()), "stmr up --secure: {status:?}\n{text}");
    let s = summary(&out);
    assert_eq!(s["healthy"], true, "{s}");
    let drops = s["runtime"]["drops"].to_string();
    assert!(!drops.contains("conflict"), "a forgery got through the access control: {drops}");
    let events: Vec<_> = s["runtime"]["events"].as_array().unwrap().iter().filter(|e| e["kind"] != "joined").collect();
    assert!(events.is_empty(), "{events:?}");
    assert!(!dir.exists(), "the run's keys outlived it: {}", dir.display());
}
