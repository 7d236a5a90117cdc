//! The web view: one self-contained page (no external scripts, styles or fonts) served over
//! plain HTTP, showing the swarm (positions, headings, who attends to whom), λ₂(G), λ₂(G∪),
//! attentional work and polarisation over time, events and drops. Live, fed by the monitor's
//! ticks ([`WebState::tick`]); or a recorded run with a time slider ([`WebState::replay`]).
//!
//! Routes: `/` the page, `/api/state?since=TICK` (live: the latest tick, the history after
//! `since`, the view, events), `/api/run` (replay: every tick). Anything else is a 404; a request
//! that is not a well-formed `GET` within 8 KiB is a 400, and no request can stop the server.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use serde_json::{Value, json};
use stmr_metrics::MetricsRow;
use stmr_proto::{AgentId, AttentionReport, PoseFrame};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use crate::live::view::View;

/// The page, with `__STMR_MODE__` replaced by `live` or `replay`.
const PAGE: &str = include_str!("web/index.html");

/// History points kept for the live charts; beyond it every second point is dropped (the charts
/// keep the whole run at half the resolution), so memory stays flat however long the run.
const HISTORY_CAP: usize = 20_000;
/// Events kept for the page.
const EVENTS_CAP: usize = 200;
/// Largest request read (bytes).
const MAX_REQUEST: usize = 8 * 1024;

/// One tick as the page draws it: every agent (id, x, y, θ, tracked target) and the metrics.
fn tick_json(frame: &PoseFrame, reports: &[AttentionReport], row: &MetricsRow) -> Value {
    let target = |id: AgentId| {
        reports.iter().find(|r| r.agent == id).and_then(|r| r.stmd.and_then(|s| s.target).or_else(|| strongest(r)))
    };
    let agents: Vec<Value> = frame.poses.iter().map(|p| json!([p.agent, p.x, p.y, p.theta, target(p.agent)])).collect();
    json!({ "tick": row.tick, "t": row.t, "agents": agents, "row": point(row) })
}

/// For a law without an STMD (Vicsek, Cucker–Smale, MA-WFI), the neighbour of the heaviest edge.
fn strongest(r: &AttentionReport) -> Option<AgentId> {
    r.edges
        .iter()
        .filter(|e| e.neighbour != r.agent && e.weight > 0.0)
        .max_by(|a, b| a.weight.total_cmp(&b.weight).then(b.neighbour.cmp(&a.neighbour)))
        .map(|e| e.neighbour)
}

/// A metrics row as the charts read it: [tick, t, λ₂(G), λ₂(G∪), W, polarisation].
fn point(row: &MetricsRow) -> Value {
    json!([row.tick, row.t, row.lambda2, row.lambda2_union, row.attentional_work, row.polarisation])
}

#[derive(Debug, Default)]
struct Live {
    meta: Value,
    latest: Option<Value>,
    /// (tick, point), oldest first, every `stride`-th tick.
    history: Vec<(u64, Value)>,
    stride: u64,
    events: VecDeque<Value>,
    view: Value,
    live_agents: Option<usize>,
}

#[derive(Debug)]
enum Content {
    Live(Box<Live>),
    /// The whole `/api/run` answer, made once.
    Replay(String),
}

/// What the page is served from.
#[derive(Debug)]
pub struct WebState {
    content: Mutex<Content>,
}

impl WebState {
    /// A live view of swarm `swarm`, waiting for its first tick.
    #[must_use]
    pub fn live(swarm: &str) -> Arc<Self> {
        let meta = json!({ "swarm": swarm });
        Arc::new(Self { content: Mutex::new(Content::Live(Box::new(Live { meta, stride: 1, ..Live::default() }))) })
    }

    /// A recorded run, every tick (`ticks`: frame, reports and metrics of each), its events.
    #[must_use]
    pub fn replay(
        scenario: &stmr_config::Scenario,
        source: &str,
        ticks: &[(PoseFrame, Vec<AttentionReport>, MetricsRow)],
        events: &[Value],
    ) -> Arc<Self> {
        let body = json!({
            "mode": "replay",
            "meta": {
                "source": source, "scenario": scenario.name, "seed": scenario.seed, "agents": scenario.agents,
                "dt": scenario.dt, "ticks": scenario.ticks(), "controller": scenario.controller.kind.name(),
            },
            "ticks": ticks.iter().map(|(f, r, m)| tick_json(f, r, m)).collect::<Vec<_>>(),
            "events": events,
        });
        Arc::new(Self { content: Mutex::new(Content::Replay(body.to_string())) })
    }

    /// A complete tick of the live run, and the monitor's view after it.
    pub fn tick(&self, frame: &PoseFrame, reports: &[AttentionReport], row: &MetricsRow, view: &View) {
        let mut content = self.content.lock().unwrap_or_else(PoisonError::into_inner);
        let Content::Live(live) = &mut *content else { return };
        if live.meta.get("agents").is_none() {
            live.meta = json!({
                "swarm": view.swarm, "scenario": view.scenario, "agents": view.agents, "ticks": view.ticks,
            });
        }
        live.latest = Some(tick_json(frame, reports, row));
        if row.tick.is_multiple_of(live.stride) {
            if live.history.len() >= HISTORY_CAP {
                live.stride *= 2;
                let stride = live.stride;
                live.history.retain(|(t, _)| t.is_multiple_of(stride));
            }
            live.history.push((row.tick, point(row)));
        }
        // Events the monitor can see: agents leaving and coming back, the end of the run.
        if live.live_agents != Some(view.live) {
            if let Some(before) = live.live_agents {
                let what = if view.live < before { "agents lost" } else { "agents back" };
                push_event(
                    live,
                    json!({"tick": row.tick, "t": row.t, "kind": what, "detail": format!("{before} → {} live agents", view.live)}),
                );
            }
            live.live_agents = Some(view.live);
        }
        if view.finished && !live.view["finished"].as_bool().unwrap_or(false) {
            push_event(
                live,
                json!({"tick": row.tick, "t": row.t, "kind": "finished", "detail": "the world announced the end of the run"}),
            );
        }
        live.view = view.json();
    }

    /// The answer to `path` (with its query): status, content type, body.
    fn answer(&self, target: &str) -> (u16, &'static str, String) {
        let (path, query) = target.split_once('?').unwrap_or((target, ""));
        let content = self.content.lock().unwrap_or_else(PoisonError::into_inner);
        match (path, &*content) {
            ("/" | "/index.html", Content::Live(_)) => {
                (200, "text/html; charset=utf-8", PAGE.replace("__STMR_MODE__", "live"))
            }
            ("/" | "/index.html", Content::Replay(_)) => {
                (200, "text/html; charset=utf-8", PAGE.replace("__STMR_MODE__", "replay"))
            }
            ("/api/state", Content::Live(live)) => {
                let since = query
                    .split('&')
                    .find_map(|kv| kv.strip_prefix("since="))
                    .and_then(|v| v.parse::<i64>().ok())
                    .unwrap_or(-1);
                let history: Vec<&Value> = live
                    .history
                    .iter()
                    .filter(|(t, _)| i64::try_from(*t).unwrap_or(i64::MAX) > since)
                    .map(|(_, p)| p)
                    .collect();
                let body = json!({
                    "mode": "live", "meta": live.meta, "latest": live.latest, "history": history,
                    "view": live.view, "events": live.events,
                });
                (200, "application/json", body.to_string())
            }
            ("/api/run", Content::Replay(body)) => (200, "application/json", body.clone()),
            _ => (404, "text/plain; charset=utf-8", format!("no page {path}\n")),
        }
    }
}

/// The replay of the run recorded in `dir`: every tick recomputed from its `run.log` with the
/// report's own tracker, its events.
///
/// # Errors
/// The log cannot be read or has no header.
pub fn replay_dir(dir: &std::path::Path) -> Result<Arc<WebState>, crate::report::ReportError> {
    use stmr_rundir::runlog::Record;
    let log = crate::report::read_run_log(dir)?;
    let mut it = log.records.into_iter();
    let Some(Record::Header { scenario, .. }) = it.next() else {
        return Err(crate::report::ReportError::NoHeader(dir.join("run.log")));
    };
    let ids: Vec<AgentId> = (0..scenario.agents).collect();
    let mut tracker = stmr_metrics::Tracker::new(&ids, scenario.monitor.weights);
    let (mut ticks, mut events) = (Vec::new(), Vec::new());
    for r in it {
        match r {
            Record::Tick { t, frame, reports, .. } => {
                let row = tracker.observe(frame.tick, t, &frame.poses, &reports);
                ticks.push((frame, reports, row));
            }
            Record::Event { tick, agent, kind, detail } => {
                events.push(json!({"tick": tick, "kind": kind, "detail": format!("agent {agent}: {detail}")}));
            }
            _ => {}
        }
    }
    Ok(WebState::replay(&scenario, &dir.display().to_string(), &ticks, &events))
}

fn push_event(live: &mut Live, event: Value) {
    if live.events.len() == EVENTS_CAP {
        live.events.pop_front();
    }
    live.events.push_back(event);
}

/// Serve `state` on `listener` until `shutdown` resolves; each connection answers one request.
pub async fn serve(listener: TcpListener, state: Arc<WebState>, shutdown: impl std::future::Future<Output = ()>) {
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => {
                    let state = Arc::clone(&state);
                    tokio::spawn(async move {
                        // A client that stalls gets nothing after 10 s.
                        let _ = tokio::time::timeout(Duration::from_secs(10), answer(stream, &state)).await;
                    });
                }
                // Out of descriptors, say: try again shortly rather than spin.
                Err(e) => {
                    tracing::warn!(error = %e, "web view: accepting a connection failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            () = &mut shutdown => return,
        }
    }
}

async fn answer(mut stream: TcpStream, state: &WebState) {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
        match stream.read(&mut chunk).await {
            Ok(0) | Err(_) => return,
            Ok(n) if buf.len() + n > MAX_REQUEST => {
                let _ = respond(&mut stream, 400, "text/plain", "request too large\n").await;
                return;
            }
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    }
    let head = String::from_utf8_lossy(&buf);
    let mut words = head.lines().next().unwrap_or_default().split_whitespace();
    let (status, kind, body) = match (words.next(), words.next()) {
        (Some("GET"), Some(target)) => state.answer(target),
        _ => (400, "text/plain; charset=utf-8", "only GET is served\n".to_owned()),
    };
    let _ = respond(&mut stream, status, kind, &body).await;
}

async fn respond(stream: &mut TcpStream, status: u16, kind: &str, body: &str) -> std::io::Result<()> {
    let reason = match status {
        200 => "OK",
        404 => "Not Found",
        _ => "Bad Request",
    };
    let mut head = String::new();
    let _ = write!(
        head,
        "HTTP/1.1 {status} {reason}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await?;
    stream.write_all(body.as_bytes()).await?;
    stream.shutdown().await
}
