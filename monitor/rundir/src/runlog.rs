//! The run log: the authoritative record of a run, written by the world (and by `stmr sim`), read
//! back by `stmr-monitor report`.
//!
//! Format, version 5 (`run.log` in the run directory; version 1 had no `sensing` in its
//! scenario, version 2 no `initial.spread`, version 3 no `[monitor]` and no feedback on the
//! attention edges, version 4 no `[camera]`):
//! - 8 bytes of magic, `STMRLOG5`;
//! - then records, each `len: u32 LE`, `crc: u32 LE`, then `len` bytes of payload, where the
//!   payload is one [`Record`] in the wire codec's bincode configuration (no version byte: the
//!   magic carries it) and `crc` is the CRC-32 (IEEE) of the payload.
//!
//! The first record is a [`Record::Header`]. Every record is written with one write and flushed, so
//! a crash of the writer loses at most the record being written; a reader reports the number of
//! the first record that is truncated or fails its checksum, and everything before it is intact.

use std::io::{self, Read, Write};

use serde::{Deserialize, Serialize};

use stmr_config::Scenario;
use stmr_proto::codec::MAX_PAYLOAD;
use stmr_proto::{AgentId, AttentionReport, ClockMode, PoseFrame, VelocityCommand};

/// First bytes of every run log.
pub const MAGIC: &[u8; 8] = b"STMRLOG5";

/// One entry of the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// What was run.
    Header { scenario: Box<Scenario>, mode: Option<ClockMode>, writer: String },
    /// Everything of one tick: the poses, and the commands and attention reports of the
    /// decisions taken from them.
    Tick { t: f64, frame: PoseFrame, commands: Vec<VelocityCommand>, reports: Vec<AttentionReport> },
    /// Something that happened to an agent (lost, joined, rejoined, watchdog, …).
    Event { tick: u64, agent: AgentId, kind: String, detail: String },
    /// Inbound samples the world dropped, by `key/reason` (written at the end).
    Drops { counts: Vec<(String, u64)> },
    /// The run ended normally after `ticks` steps.
    End { ticks: u64, wall_seconds: f64 },
    /// Inbound samples another process (`monitor`, `agent/<id>`) dropped, by `key/reason`, as it
    /// answered the world at the end of the run (written before [`Record::End`]).
    ProcessDrops { process: String, counts: Vec<(String, u64)> },
}

/// CRC-32 (IEEE 802.3, reflected, as zlib and PNG use), by `crc32fast`.
#[must_use]
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_PAYLOAD>()
}

/// Writes records.
#[derive(Debug)]
pub struct LogWriter<W: Write> {
    out: W,
    records: u64,
}

impl<W: Write> LogWriter<W> {
    /// Start a log (writes the magic).
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(MAGIC)?;
        out.flush()?;
        Ok(Self { out, records: 0 })
    }

    /// Append one record and flush it.
    pub fn write(&mut self, record: &Record) -> io::Result<()> {
        let payload = bincode::serde::encode_to_vec(record, config()).map_err(io::Error::other)?;
        let len = u32::try_from(payload.len()).map_err(|_| io::Error::other("record larger than 4 GiB"))?;
        let mut buf = Vec::with_capacity(payload.len() + 8);
        buf.extend_from_slice(&len.to_le_bytes());
        buf.extend_from_slice(&crc32(&payload).to_le_bytes());
        buf.extend_from_slice(&payload);
        self.out.write_all(&buf)?;
        self.out.flush()?;
        self.records += 1;
        Ok(())
    }

    /// Records written so far.
    #[must_use]
    pub fn records(&self) -> u64 {
        self.records
    }
}

/// Where and why a log stops being readable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("record {record} (byte {offset}): {reason}")]
pub struct LogError {
    /// 0-based number of the first unreadable record (the header is record 0).
    pub record: u64,
    /// Byte offset where that record starts.
    pub offset: u64,
    pub reason: String,
}

/// A log read back: every intact record, and the error that stopped the reading, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    pub records: Vec<Record>,
    pub error: Option<LogError>,
}

impl Log {
    /// Every tick's frame, in the order recorded.
    #[must_use]
    pub fn frames(&self) -> Vec<&PoseFrame> {
        self.records
            .iter()
            .filter_map(|r| if let Record::Tick { frame, .. } = r { Some(frame) } else { None })
            .collect()
    }
}

/// Read a whole log. Never panics; a damaged log yields the records before the damage.
pub fn read_log(mut input: impl Read) -> io::Result<Log> {
    let mut bytes = Vec::new();
    input.read_to_end(&mut bytes)?;
    Ok(parse_log(&bytes))
}

/// Parse a log held in memory.
#[must_use]
pub fn parse_log(bytes: &[u8]) -> Log {
    let mut records = Vec::new();
    let fail = |records: Vec<Record>, record: u64, offset: usize, reason: String| Log {
        records,
        error: Some(LogError { record, offset: offset as u64, reason }),
    };
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        let reason = match bytes.get(..MAGIC.len()) {
            Some(m) if m.starts_with(b"STMRLOG") => format!(
                "a run log of format version {} (an older stmr wrote it); this one reads version 5: its CSV files and summary.json are still readable",
                char::from(m[7])
            ),
            _ => "not an STMR run log (bad magic)".into(),
        };
        return fail(records, 0, 0, reason);
    }
    let mut at = MAGIC.len();
    let mut n = 0u64;
    while at < bytes.len() {
        let Some(head) = bytes.get(at..at + 8) else {
            return fail(records, n, at, "truncated record header".into());
        };
        let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let crc = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
        if len > MAX_PAYLOAD {
            return fail(records, n, at, format!("record length {len} exceeds {MAX_PAYLOAD}"));
        }
        let Some(payload) = bytes.get(at + 8..at + 8 + len) else {
            return fail(records, n, at, format!("truncated: {len} bytes announced, {} present", bytes.len() - at - 8));
        };
        if crc32(payload) != crc {
            return fail(records, n, at, "checksum mismatch".into());
        }
        match bincode::serde::decode_from_slice::<Record, _>(payload, config()) {
            Ok((r, used)) if used == len => records.push(r),
            Ok(_) => return fail(records, n, at, "trailing bytes in record".into()),
            Err(e) => return fail(records, n, at, format!("undecodable record: {e}")),
        }
        if n == 0 && !matches!(records.first(), Some(Record::Header { .. })) {
            return fail(Vec::new(), 0, MAGIC.len(), "first record is not a header".into());
        }
        at += 8 + len;
        n += 1;
    }
    Log { records, error: None }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stmr_proto::Pose;

    #[test]
    fn crc32_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    fn sample_log() -> (Vec<u8>, Vec<Record>) {
        let scenario = Scenario::from_toml_str(
            "name = \"minimal\"\nagents = 3\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n",
            "m.toml",
        )
        .unwrap();
        let pose = Pose { agent: 0, tick: 0, stamp: 0.0, x: 1.0, y: 2.0, theta: 0.3, v: 0.1, omega: 0.0 };
        let mut records = vec![Record::Header {
            scenario: Box::new(scenario),
            mode: Some(ClockMode::Lockstep),
            writer: "test".into(),
        }];
        for tick in 0..5 {
            records.push(Record::Tick {
                t: tick as f64 * 0.05,
                frame: PoseFrame { tick, stamp: tick as f64 * 0.05, poses: vec![Pose { tick, ..pose }] },
                commands: vec![VelocityCommand { agent: 0, tick, v: 0.1, omega: 0.01 * tick as f64 }],
                reports: vec![AttentionReport { agent: 0, tick, edges: vec![], stmd: None }],
            });
        }
        records.push(Record::Event { tick: 3, agent: 0, kind: "lost".into(), detail: "test".into() });
        records.push(Record::End { ticks: 4, wall_seconds: 0.5 });
        let mut w = LogWriter::new(Vec::new()).unwrap();
        for r in &records {
            w.write(r).unwrap();
        }
        (w.out, records)
    }

    #[test]
    fn a_log_of_an_older_format_says_so() {
        let mut old = b"STMRLOG4".to_vec();
        old.extend_from_slice(&[0; 16]);
        let e = parse_log(&old).error.unwrap();
        assert!(e.reason.contains("format version 4") && e.reason.contains("reads version 5"), "{}", e.reason);
        assert!(parse_log(b"GARBAGE!").error.unwrap().reason.contains("bad magic"));
    }

    #[test]
    fn round_trip() {
        let (bytes, records) = sample_log();
        let log = parse_log(&bytes);
        assert_eq!(log.error, None);
        assert_eq!(log.records, records);
    }

    #[test]
    fn truncation_anywhere_keeps_every_record_before_it() {
        let (bytes, records) = sample_log();
        // Record boundaries, to know which record each cut falls in.
        let mut starts = vec![MAGIC.len()];
        let mut at = MAGIC.len();
        while at < bytes.len() {
            let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
            at += 8 + len;
            starts.push(at);
        }
        for cut in MAGIC.len()..bytes.len() {
            let log = parse_log(&bytes[..cut]);
            let complete = starts.iter().filter(|&&s| s <= cut).count() - 1;
            assert_eq!(log.records, records[..complete], "cut at {cut}");
            let at_boundary = starts.contains(&cut);
            assert_eq!(log.error.is_none(), at_boundary, "cut at {cut}");
            if let Some(e) = log.error {
                assert_eq!(e.record, complete as u64);
                assert_eq!(e.offset, starts[complete] as u64);
            }
        }
    }

    /// A record whose checksum was recomputed over hostile bytes (anyone can): the reader keeps
    /// what came before, never panics, and never allocates what a length inside claims.
    #[test]
    fn records_with_a_forged_checksum_over_hostile_bytes_never_panic() {
        use rand::{RngExt, SeedableRng};
        let (bytes, records) = sample_log();
        let payloads: Vec<Vec<u8>> = {
            let mut out = Vec::new();
            let mut at = MAGIC.len();
            while at < bytes.len() {
                let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
                out.push(bytes[at + 8..at + 8 + len].to_vec());
                at += 8 + len;
            }
            out
        };
        let cases = std::env::var("STMR_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(5000);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let mut decoded = 0;
        for _ in 0..cases {
            // A real record's payload with bytes changed, cut or extended; or random bytes; or a
            // varint claiming an enormous length.
            let mut p = payloads[rng.random_range(0..payloads.len())].clone();
            match rng.random_range(0..4) {
                0 => {
                    for _ in 0..rng.random_range(1..6) {
                        let i = rng.random_range(0..p.len());
                        p[i] = rng.random();
                    }
                }
                1 => p.truncate(rng.random_range(0..p.len())),
                2 => p = (0..rng.random_range(0..200)).map(|_| rng.random()).collect(),
                _ => {
                    let i = rng.random_range(0..p.len());
                    p.splice(i..i, [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]);
                }
            }
            let mut log = bytes.clone();
            log.extend((p.len() as u32).to_le_bytes());
            log.extend(crc32(&p).to_le_bytes());
            log.extend(&p);
            let read = parse_log(&log);
            assert_eq!(read.records[..records.len()], records[..], "the intact records are kept");
            match read.error {
                None => {
                    assert_eq!(read.records.len(), records.len() + 1);
                    decoded += 1;
                }
                Some(e) => assert_eq!(e.record, records.len() as u64, "{e:?}"),
            }
        }
        // Some changed records still decode (a changed number): both paths were taken.
        assert!(decoded > 0, "no forged record decoded");
    }

    #[test]
    fn a_flipped_byte_is_caught_by_the_checksum_of_its_record() {
        let (bytes, records) = sample_log();
        let mut bad = bytes.clone();
        let third = {
            let mut at = MAGIC.len();
            for _ in 0..3 {
                at += 8 + u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
            }
            at
        };
        bad[third + 12] ^= 0x40;
        let log = parse_log(&bad);
        assert_eq!(log.records, records[..3]);
        let e = log.error.unwrap();
        assert_eq!((e.record, e.offset, e.reason.as_str()), (3, third as u64, "checksum mismatch"));
        assert!(parse_log(b"NOTALOG!").error.is_some());
        assert!(parse_log(b"").error.is_some());
    }
}
