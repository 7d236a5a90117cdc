//! A fault-injecting TCP proxy for the network-fault tests: every byte a client sends to the
//! upstream (a Zenoh router), and every byte back, is held for a delay drawn per chunk from
//! `delay ± jitter` (seeded), without reordering the stream (TCP cannot reorder: a chunk leaves no
//! earlier than the one before it); and [`FaultProxy::stall`] holds both directions of every
//! connection for a while, as a Wi-Fi link that stops moving does.
//!
//! Threads only, no runtime; everything stops when the proxy is dropped.

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What the proxy does to the traffic.
#[derive(Debug, Clone, Copy, Default)]
pub struct Faults {
    /// Mean one-way delay of every chunk.
    pub delay: Duration,
    /// Half-width of the uniform jitter around `delay`.
    pub jitter: Duration,
    /// Seed of the jitter.
    pub seed: u64,
}

#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    /// Nanoseconds after `epoch` until which nothing moves.
    stall_until: AtomicU64,
    /// Bytes forwarded, both directions.
    bytes: AtomicU64,
    streams: Mutex<Vec<TcpStream>>,
}

/// A running proxy: clients connect to [`FaultProxy::endpoint`].
#[derive(Debug)]
pub struct FaultProxy {
    port: u16,
    shared: Arc<Shared>,
    epoch: Instant,
}

/// SplitMix64: a seeded stream of jitters (the proxy needs no more).
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl FaultProxy {
    /// Listen on a free loopback port and forward every connection to `upstream`.
    ///
    /// # Panics
    /// When no loopback port can be bound.
    #[must_use]
    pub fn start(upstream: SocketAddr, faults: Faults) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("binding the proxy");
        let port = listener.local_addr().expect("proxy address").port();
        let shared = Arc::new(Shared::default());
        let epoch = Instant::now();
        let s = Arc::clone(&shared);
        std::thread::spawn(move || {
            let mut seed = faults.seed;
            for client in listener.incoming() {
                if s.stop.load(Ordering::Relaxed) {
                    break;
                }
                let Ok(client) = client else { continue };
                // A router that is down refuses: so does the proxy (the client retries).
                let Ok(server) = TcpStream::connect(upstream) else { continue };
                let _ = (client.set_nodelay(true), server.set_nodelay(true));
                seed = splitmix(&mut seed);
                for (from, to, seed) in [(&client, &server, seed), (&server, &client, seed ^ 0x5555)] {
                    let (Ok(from), Ok(to)) = (from.try_clone(), to.try_clone()) else { continue };
                    if let Ok(mut list) = s.streams.lock() {
                        list.extend(from.try_clone().ok());
                    }
                    pump(from, to, faults, seed, Arc::clone(&s), epoch);
                }
            }
        });
        Self { port, shared, epoch }
    }

    /// The endpoint clients connect to.
    #[must_use]
    pub fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }

    /// Hold everything, both ways, on every connection, for `d` from now.
    pub fn stall(&self, d: Duration) {
        let until = (self.epoch.elapsed() + d).as_nanos();
        self.shared.stall_until.store(u64::try_from(until).unwrap_or(u64::MAX), Ordering::Relaxed);
    }

    /// Bytes forwarded so far, both directions.
    #[must_use]
    pub fn bytes(&self) -> u64 {
        self.shared.bytes.load(Ordering::Relaxed)
    }
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Ok(list) = self.shared.streams.lock() {
            for s in list.iter() {
                let _ = s.shutdown(Shutdown::Both);
            }
        }
        // Wake the accept loop so it sees `stop`.
        let _ = TcpStream::connect(("127.0.0.1", self.port));
    }
}

/// Bytes read, and when they may leave.
type Chunk = (Instant, Vec<u8>);

/// One direction: a reader that stamps each chunk with its release time, and a writer that
/// sends it then (and not during a stall).
fn pump(mut from: TcpStream, mut to: TcpStream, faults: Faults, mut seed: u64, s: Arc<Shared>, epoch: Instant) {
    let (tx, rx): (Sender<Chunk>, Receiver<Chunk>) = channel();
    let reader_shared = Arc::clone(&s);
    std::thread::spawn(move || {
        let mut last = Instant::now();
        let mut buf = vec![0u8; 64 * 1024];
        loop {
            let n = match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => n,
            };
            if reader_shared.stop.load(Ordering::Relaxed) {
                break;
            }
            let jitter = faults.jitter.as_secs_f64();
            #[allow(clippy::cast_precision_loss)] // a uniform draw in [0, 1)
            let u = (splitmix(&mut seed) >> 11) as f64 / (1u64 << 53) as f64;
            let delay = (faults.delay.as_secs_f64() + jitter * (2.0 * u - 1.0)).max(0.0);
            last = last.max(Instant::now() + Duration::from_secs_f64(delay));
            if tx.send((last, buf[..n].to_vec())).is_err() {
                break;
            }
        }
        let _ = from.shutdown(Shutdown::Read);
    });
    std::thread::spawn(move || {
        for (at, bytes) in rx {
            loop {
                let stall = epoch + Duration::from_nanos(s.stall_until.load(Ordering::Relaxed));
                let until = at.max(stall);
                let now = Instant::now();
                if until <= now {
                    break;
                }
                std::thread::sleep((until - now).min(Duration::from_millis(5)));
            }
            if s.stop.load(Ordering::Relaxed) || to.write_all(&bytes).is_err() {
                break;
            }
            s.bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        }
        let _ = to.shutdown(Shutdown::Write);
    });
}
