//! The Zenoh floor: ping-pongs through a router, the least a tick (the world's frame out, an
//! agent's command back) can cost on this transport.
//!
//! The echo is a client process answering in Zenoh's callback, as an agent decides on a frame;
//! `stmr bench` reads its CPU time and context switches per round trip from `/proc`. The pinger
//! is either the router's own process (the path of a run whose world hosts the router) or a
//! second client process (a run whose router is a process of its own).

use std::time::{Duration, Instant};

use serde::Serialize;
use stmr_net::{NetError, ZenohContext, payload};
use zenoh::Wait as _;

/// Round-trip times of one ping-pong series.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Floor {
    pub round_trips: u64,
    /// Time between the starts of two round trips (0: back to back).
    pub gap_ms: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// The echo process's CPU time per round trip (µs): one message in, one out, as an agent's
    /// tick. NaN when it was not measured.
    pub echo_cpu_per_round_trip_us: f64,
    /// The echo process's context switches per round trip.
    pub echo_switches_per_round_trip: f64,
    /// The CPU time per round trip (µs) of the process hosting the router: the router's part,
    /// and the pinger's when it is the router's own session (as the world is). NaN when it
    /// was not measured.
    pub router_cpu_per_round_trip_us: f64,
}

/// Why the ping-pong failed.
#[derive(Debug, thiserror::Error)]
pub enum FloorError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error("the echo did not answer ping {0} within 2 s")]
    NoEcho(u64),
}

/// The floor's own keys: outside the swarm protocol's `stmr/` namespace (and its key table), on
/// the bench's private router only.
fn keys(series: &str) -> (String, String) {
    (format!("bench-floor/{series}/ping"), format!("bench-floor/{series}/pong"))
}

/// A frame-sized payload (a 20-agent pose frame is about 500 bytes).
pub const PAYLOAD: usize = 512;

/// Answer every ping with a pong of the same payload, in Zenoh's callback, until `shutdown`.
pub async fn echo(
    session: &zenoh::Session,
    swarm: &str,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), FloorError> {
    let (ping, pong) = keys(swarm);
    let publisher = session.declare_publisher(pong).await.context("declaring the pong publisher")?;
    let _pings = session
        .declare_subscriber(ping)
        .callback(move |s| {
            // A lost pong shows as the pinger's timeout.
            let _ = publisher.put(payload(&s).into_owned()).wait();
        })
        .await
        .context("subscribing to pings")?;
    shutdown.await;
    Ok(())
}

/// Round-trip times (ms) of `count` round trips, one at a time and `gap` apart, after a warm-up
/// of a tenth as many; the first pong also proves that the echo is up. `measured` is called
/// once when the warm-up is over and once at the end.
pub async fn ping(
    session: &zenoh::Session,
    swarm: &str,
    count: u64,
    gap: Duration,
    mut measured: impl FnMut(),
) -> Result<Vec<f64>, FloorError> {
    let (ping, pong) = keys(swarm);
    let publisher = session.declare_publisher(ping).await.context("declaring the ping publisher")?;
    let pongs = session.declare_subscriber(pong).await.context("subscribing to pongs")?;
    let mut body = vec![0u8; PAYLOAD];
    // Until the echo answers (it may still be connecting), ping every 100 ms.
    let up = Instant::now();
    loop {
        publisher.put(body.clone()).await.context("pinging")?;
        if tokio::time::timeout(Duration::from_millis(100), pongs.recv_async()).await.is_ok() {
            break;
        }
        if up.elapsed() > Duration::from_secs(30) {
            return Err(FloorError::NoEcho(0));
        }
    }
    // Pongs of the warm-up that were still on their way.
    tokio::time::sleep(Duration::from_millis(200)).await;
    while pongs.try_recv().ok().flatten().is_some() {}
    let warmup = count / 10;
    let mut rtts = Vec::with_capacity(usize::try_from(count).unwrap_or(0));
    let mut next = Instant::now();
    for i in 0..warmup + count {
        if i == warmup {
            measured();
        }
        if !gap.is_zero() {
            tokio::time::sleep_until(next.into()).await;
            next += gap;
        }
        body[..8].copy_from_slice(&i.to_le_bytes());
        let sent = Instant::now();
        publisher.put(body.clone()).await.context("pinging")?;
        loop {
            let s = tokio::time::timeout(Duration::from_secs(2), pongs.recv_async())
                .await
                .map_err(|_| FloorError::NoEcho(i))?
                .map_err(|_| FloorError::NoEcho(i))?;
            if payload(&s).get(..8) == Some(&i.to_le_bytes()[..]) {
                break;
            }
        }
        if i >= warmup {
            rtts.push(sent.elapsed().as_secs_f64() * 1e3);
        }
    }
    measured();
    Ok(rtts)
}
