//! The wire codec: one protocol-version byte, then bincode 2 (`config::standard()`) with an
//! explicit size limit. Decoding rejects other versions, oversized payloads, trailing bytes and
//! non-finite numbers, each with its own [`CodecError`] so callers can count drops by kind.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::msg::{AttentionReport, ClockTick, CmdMsg, DropCounts, FrameMsg, Pose, PoseFrame, VelocityCommand};

/// Version byte that starts every payload.
/// 2: scenarios carry `sensing` (noise and latency of perception).
/// 3: frames, clocks and commands carry their run; a command carries its attention report (one
/// publication per agent-tick; `attention/<id>` is gone).
/// 4: scenarios carry `initial.spread` (headings within ±s of a common heading).
/// 5: attention edges carry `feedback` (the magnitude of the term taken from the neighbour);
/// scenarios carry `[monitor]` (which edge weight the graphs use).
/// 6: scenarios carry `[camera]` and `render.flow` may be `image` (flow measured on images).
/// 7: scenarios carry `initial.min_separation`, `[contact]` (bodies that cannot overlap) and an
/// initial speed per explicit pose.
/// 8: scenarios carry `sensing.range` (a vision range).
/// 9: scenarios carry `sensing.frames` (near frames on `near/<id>` or the whole frame).
pub const PROTOCOL_VERSION: u8 = 9;

/// Largest payload accepted, version byte included (1 MiB: a pose frame of ~16 000 agents).
pub const MAX_PAYLOAD: usize = 1 << 20;

type Config = bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<MAX_PAYLOAD>,
>;

const fn config() -> Config {
    bincode::config::standard().with_limit::<MAX_PAYLOAD>()
}

/// Why a payload was rejected.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum CodecError {
    #[error("empty payload")]
    Empty,
    #[error("payload of {len} bytes exceeds the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
    #[error("protocol version {found}, expected {expected}")]
    Version { found: u8, expected: u8 },
    #[error("{kind}: decode failed: {reason}")]
    Decode { kind: &'static str, reason: String },
    #[error("{kind}: {extra} trailing bytes after the message")]
    Trailing { kind: &'static str, extra: usize },
    #[error("{kind}: invalid field `{field}`: {reason}")]
    Invalid { kind: &'static str, field: &'static str, reason: String },
    #[error("{kind}: encode failed: {reason}")]
    Encode { kind: &'static str, reason: String },
}

impl CodecError {
    /// A short stable label, for drop counters.
    #[must_use]
    pub fn label(&self) -> &'static str {
        match self {
            Self::Empty => "empty",
            Self::TooLarge { .. } => "too-large",
            Self::Version { .. } => "version",
            Self::Decode { .. } => "decode",
            Self::Trailing { .. } => "trailing",
            Self::Invalid { .. } => "invalid",
            Self::Encode { .. } => "encode",
        }
    }
}

/// A field that failed validation: the typed error of every `validate`/`check` (wire messages,
/// scenarios, fleets, ROS messages).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("field `{field}`: {reason}")]
pub struct Invalid {
    /// Dotted path of the field.
    pub field: &'static str,
    pub reason: String,
}

impl Invalid {
    /// `field` is invalid because `reason`.
    pub fn new(field: &'static str, reason: impl Into<String>) -> Self {
        Self { field, reason: reason.into() }
    }
}

/// Check that `x` is finite.
pub fn finite(field: &'static str, x: f64) -> Result<(), Invalid> {
    if x.is_finite() { Ok(()) } else { Err(Invalid::new(field, format!("{x} is not finite"))) }
}

/// A type that travels on the wire.
pub trait Message: Serialize + DeserializeOwned {
    /// Name used in errors and logs.
    const KIND: &'static str;
    /// Semantic checks after decoding (finite numbers, ordering, ranges).
    fn validate(&self) -> Result<(), Invalid>;
}

/// The longest payload a frame of a run of `agents` can take (every varint at its longest):
/// receivers judge a frame's size against their own run before decoding it, so a forged frame of
/// thousands of poses costs them nothing but the check.
#[must_use]
pub const fn max_frame_len(agents: u32) -> usize {
    // version, run, tick, stamp, pose count; a pose: agent, tick, six f64.
    1 + 9 + 9 + 8 + 9 + (agents as usize) * (5 + 9 + 6 * 8)
}

/// The longest payload a command of a run of `agents` can take: its velocity command and an
/// attention report with an edge to every other agent and an STMD report.
#[must_use]
pub const fn max_cmd_len(agents: u32) -> usize {
    let edges = if agents == 0 { 0 } else { agents as usize - 1 };
    // version, run; agent, tick, v, ω; the report's tag, agent, tick, edge count, edges
    // (neighbour, weight, feedback); the STMD report's tag, peak, bearing, candidate, target,
    // switched, tokens.
    1 + 9 + (5 + 9 + 8 + 8) + 1 + 5 + 9 + 9 + edges * (5 + 8 + 8) + 1 + 8 + 8 + (1 + 5) + (1 + 5) + 1 + 8
}

/// Encode a message: version byte + bincode.
pub fn encode<M: Message>(msg: &M) -> Result<Vec<u8>, CodecError> {
    msg.validate().map_err(|e| CodecError::Invalid { kind: M::KIND, field: e.field, reason: e.reason })?;
    let mut out = vec![PROTOCOL_VERSION];
    bincode::serde::encode_into_std_write(msg, &mut out, config())
        .map_err(|e| CodecError::Encode { kind: M::KIND, reason: e.to_string() })?;
    if out.len() > MAX_PAYLOAD {
        return Err(CodecError::TooLarge { len: out.len(), max: MAX_PAYLOAD });
    }
    Ok(out)
}

/// Decode and validate a payload. Never panics, never allocates beyond [`MAX_PAYLOAD`].
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, CodecError> {
    let (&version, body) = bytes.split_first().ok_or(CodecError::Empty)?;
    if bytes.len() > MAX_PAYLOAD {
        return Err(CodecError::TooLarge { len: bytes.len(), max: MAX_PAYLOAD });
    }
    if version != PROTOCOL_VERSION {
        return Err(CodecError::Version { found: version, expected: PROTOCOL_VERSION });
    }
    let (msg, used): (M, usize) = bincode::serde::decode_from_slice(body, config())
        .map_err(|e| CodecError::Decode { kind: M::KIND, reason: e.to_string() })?;
    if used != body.len() {
        return Err(CodecError::Trailing { kind: M::KIND, extra: body.len() - used });
    }
    msg.validate().map_err(|e| CodecError::Invalid { kind: M::KIND, field: e.field, reason: e.reason })?;
    Ok(msg)
}

fn validate_pose(p: &Pose) -> Result<(), Invalid> {
    finite("stamp", p.stamp)?;
    finite("x", p.x)?;
    finite("y", p.y)?;
    finite("theta", p.theta)?;
    finite("v", p.v)?;
    finite("omega", p.omega)
}

impl Message for Pose {
    const KIND: &'static str = "pose";
    fn validate(&self) -> Result<(), Invalid> {
        validate_pose(self)
    }
}

impl Message for PoseFrame {
    const KIND: &'static str = "pose-frame";
    fn validate(&self) -> Result<(), Invalid> {
        finite("stamp", self.stamp)?;
        for p in &self.poses {
            validate_pose(p)?;
        }
        if self.poses.windows(2).any(|w| w[0].agent >= w[1].agent) {
            return Err(Invalid::new("poses", "not sorted by agent id, or a duplicate id"));
        }
        Ok(())
    }
}

impl Message for VelocityCommand {
    const KIND: &'static str = "command";
    fn validate(&self) -> Result<(), Invalid> {
        finite("v", self.v)?;
        finite("omega", self.omega)
    }
}

impl Message for AttentionReport {
    const KIND: &'static str = "attention";
    fn validate(&self) -> Result<(), Invalid> {
        for e in &self.edges {
            finite("edges.weight", e.weight)?;
            if e.weight < 0.0 {
                return Err(Invalid::new("edges.weight", format!("{} is negative", e.weight)));
            }
            finite("edges.feedback", e.feedback)?;
            if e.feedback < 0.0 {
                return Err(Invalid::new("edges.feedback", format!("{} is negative", e.feedback)));
            }
            if e.neighbour == self.agent {
                return Err(Invalid::new("edges.neighbour", "an agent cannot attend to itself"));
            }
        }
        if let Some(s) = &self.stmd {
            finite("stmd.peak_flow", s.peak_flow)?;
            finite("stmd.bearing", s.bearing)?;
            finite("stmd.tokens", s.tokens)?;
        }
        Ok(())
    }
}

impl Message for FrameMsg {
    const KIND: &'static str = "frame";
    fn validate(&self) -> Result<(), Invalid> {
        self.frame.validate()
    }
}

impl Message for CmdMsg {
    const KIND: &'static str = "cmd";
    fn validate(&self) -> Result<(), Invalid> {
        self.command.validate()?;
        if let Some(a) = &self.attention {
            a.validate()?;
            if a.agent != self.command.agent || a.tick != self.command.tick {
                return Err(Invalid::new("attention", "names another agent or tick than its command"));
            }
        }
        Ok(())
    }
}

impl Message for ClockTick {
    const KIND: &'static str = "clock";
    fn validate(&self) -> Result<(), Invalid> {
        finite("stamp", self.stamp)?;
        finite("dt", self.dt)?;
        if self.dt <= 0.0 {
            return Err(Invalid::new("dt", "must be > 0"));
        }
        Ok(())
    }
}

impl Message for DropCounts {
    const KIND: &'static str = "drops";
    fn validate(&self) -> Result<(), Invalid> {
        if self.counts.len() > Self::MAX_COUNTERS {
            return Err(Invalid::new(
                "counts",
                format!("{} counters, at most {}", self.counts.len(), Self::MAX_COUNTERS),
            ));
        }
        let name_ok = |n: &str| {
            !n.is_empty()
                && n.len() <= Self::MAX_NAME
                && n.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'/' | b'-' | b'_'))
        };
        if let Some((n, _)) = self.counts.iter().find(|(n, _)| !name_ok(n)) {
            return Err(Invalid::new("counts", format!("bad counter name {n:?}")));
        }
        if self.counts.windows(2).any(|w| w[0].0 >= w[1].0) {
            return Err(Invalid::new("counts", "not sorted by name, or a duplicate name"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{AttentionEdge, ClockMode, StmdReport};
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn finite_f64() -> impl Strategy<Value = f64> {
        prop::num::f64::NORMAL | prop::num::f64::ZERO | prop::num::f64::SUBNORMAL
    }

    fn pose() -> impl Strategy<Value = Pose> {
        (any::<u32>(), any::<u64>(), finite_f64(), finite_f64(), finite_f64(), finite_f64(), finite_f64(), finite_f64())
            .prop_map(|(agent, tick, stamp, x, y, theta, v, omega)| Pose { agent, tick, stamp, x, y, theta, v, omega })
    }

    fn frame() -> impl Strategy<Value = PoseFrame> {
        (any::<u64>(), finite_f64(), prop::collection::vec(pose(), 0..40)).prop_map(|(tick, stamp, mut poses)| {
            poses.sort_by_key(|p| p.agent);
            poses.dedup_by_key(|p| p.agent);
            PoseFrame { tick, stamp, poses }
        })
    }

    fn attention() -> impl Strategy<Value = AttentionReport> {
        let edge = (any::<u32>(), 0.0..1e6f64, 0.0..1e3f64).prop_map(|(neighbour, weight, feedback)| AttentionEdge {
            neighbour,
            weight,
            feedback,
        });
        let stmd = prop::option::of(
            (
                finite_f64(),
                finite_f64(),
                prop::option::of(any::<u32>()),
                prop::option::of(any::<u32>()),
                any::<bool>(),
                0.0..10.0f64,
            )
                .prop_map(|(peak_flow, bearing, candidate, target, switched, tokens)| StmdReport {
                    peak_flow,
                    bearing,
                    candidate,
                    target,
                    switched,
                    tokens,
                }),
        );
        (any::<u32>(), any::<u64>(), prop::collection::vec(edge, 0..30), stmd).prop_map(
            |(agent, tick, mut edges, stmd)| {
                edges.retain(|e| e.neighbour != agent);
                AttentionReport { agent, tick, edges, stmd }
            },
        )
    }

    #[test]
    fn an_invalid_field_is_a_typed_error_naming_the_field() {
        let e = finite("pose.x", f64::NAN).unwrap_err();
        assert_eq!(e, Invalid { field: "pose.x", reason: "NaN is not finite".into() });
        assert_eq!(e.to_string(), "field `pose.x`: NaN is not finite");
        let boxed: Box<dyn std::error::Error> = Box::new(e);
        assert!(boxed.source().is_none());
    }

    #[test]
    fn an_edge_weight_or_feedback_that_is_negative_or_not_finite_is_refused_by_name() {
        let report = |weight, feedback| AttentionReport {
            agent: 0,
            tick: 1,
            edges: vec![AttentionEdge { neighbour: 1, weight, feedback }],
            stmd: None,
        };
        assert!(encode(&report(1.0, 0.0)).is_ok());
        for (w, f, field) in [
            (-1.0, 0.5, "edges.weight"),
            (f64::NAN, 0.5, "edges.weight"),
            (1.0, -0.5, "edges.feedback"),
            (1.0, f64::INFINITY, "edges.feedback"),
        ] {
            match encode(&report(w, f)) {
                Err(CodecError::Invalid { field: got, .. }) => assert_eq!(got, field, "{w} {f}"),
                other => panic!("{w} {f}: {other:?}"),
            }
        }
    }

    proptest! {
        #[test]
        fn pose_round_trips(p in pose()) {
            prop_assert_eq!(decode::<Pose>(&encode(&p).unwrap()).unwrap(), p);
        }

        #[test]
        fn frame_round_trips(f in frame()) {
            prop_assert_eq!(decode::<PoseFrame>(&encode(&f).unwrap()).unwrap(), f);
        }

        #[test]
        fn command_round_trips(agent in any::<u32>(), tick in any::<u64>(), v in finite_f64(), omega in finite_f64()) {
            let c = VelocityCommand { agent, tick, v, omega };
            prop_assert_eq!(decode::<VelocityCommand>(&encode(&c).unwrap()).unwrap(), c);
        }

        #[test]
        fn attention_round_trips(a in attention()) {
            prop_assert_eq!(decode::<AttentionReport>(&encode(&a).unwrap()).unwrap(), a);
        }

        #[test]
        fn clock_round_trips(run in any::<u64>(), tick in any::<u64>(), stamp in finite_f64(), dt in 1e-6..10.0f64, m in 0..3u8, ticks in prop::option::of(any::<u64>()), finished in any::<bool>()) {
            let mode = [ClockMode::Lockstep, ClockMode::Realtime, ClockMode::Relay][usize::from(m)];
            let c = ClockTick { run, tick, stamp, dt, mode, ticks, finished };
            prop_assert_eq!(decode::<ClockTick>(&encode(&c).unwrap()).unwrap(), c);
        }

        #[test]
        fn frame_messages_round_trip(run in any::<u64>(), frame in frame()) {
            let m = FrameMsg { run, frame };
            prop_assert_eq!(decode::<FrameMsg>(&encode(&m).unwrap()).unwrap(), m);
        }

        #[test]
        fn cmd_messages_round_trip(run in any::<u64>(), a in attention(), v in finite_f64(), omega in finite_f64(), with in any::<bool>()) {
            let command = VelocityCommand { agent: a.agent, tick: a.tick, v, omega };
            let m = CmdMsg { run, command, attention: with.then_some(a) };
            prop_assert_eq!(decode::<CmdMsg>(&encode(&m).unwrap()).unwrap(), m);
        }

        #[test]
        fn every_truncation_of_a_frame_is_rejected(f in frame()) {
            let bytes = encode(&f).unwrap();
            for cut in 0..bytes.len() {
                prop_assert!(decode::<PoseFrame>(&bytes[..cut]).is_err());
            }
        }
    }

    #[test]
    fn random_bytes_never_panic_and_never_decode_to_invalid_messages() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20_000 {
            let len = rng.random_range(0..200usize);
            let mut bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
            if !bytes.is_empty() && rng.random_bool(0.8) {
                bytes[0] = PROTOCOL_VERSION;
            }
            if let Ok(f) = decode::<PoseFrame>(&bytes) {
                assert!(f.validate().is_ok());
            }
            if let Ok(a) = decode::<AttentionReport>(&bytes) {
                assert!(a.validate().is_ok());
            }
            let _ = decode::<Pose>(&bytes);
            let _ = decode::<VelocityCommand>(&bytes);
            let _ = decode::<ClockTick>(&bytes);
            if let Ok(m) = decode::<FrameMsg>(&bytes) {
                assert!(m.validate().is_ok());
            }
            if let Ok(m) = decode::<CmdMsg>(&bytes) {
                assert!(m.validate().is_ok());
            }
            if let Ok(d) = decode::<DropCounts>(&bytes) {
                assert!(d.validate().is_ok());
            }
        }
    }

    #[test]
    fn hostile_length_prefix_is_rejected_without_allocating() {
        // version, tick 0, stamp 0.0, then a varint claiming u64::MAX poses.
        let mut bytes = vec![PROTOCOL_VERSION, 0];
        bytes.extend_from_slice(&0f64.to_le_bytes());
        bytes.push(0xFF);
        bytes.extend_from_slice(&u64::MAX.to_le_bytes());
        let err = decode::<PoseFrame>(&bytes).unwrap_err();
        assert_eq!(err.label(), "decode", "{err}");
    }

    #[test]
    fn version_trailing_oversize_and_nan_are_typed_errors() {
        let c = VelocityCommand { agent: 3, tick: 9, v: 0.1, omega: -0.2 };
        let mut bytes = encode(&c).unwrap();
        bytes[0] = PROTOCOL_VERSION + 1;
        assert!(matches!(decode::<VelocityCommand>(&bytes), Err(CodecError::Version { .. })));
        let mut bytes = encode(&c).unwrap();
        bytes.push(0);
        assert!(matches!(decode::<VelocityCommand>(&bytes), Err(CodecError::Trailing { extra: 1, .. })));
        assert!(matches!(decode::<VelocityCommand>(&[]), Err(CodecError::Empty)));
        let big = vec![PROTOCOL_VERSION; MAX_PAYLOAD + 1];
        assert!(matches!(decode::<VelocityCommand>(&big), Err(CodecError::TooLarge { .. })));

        // A NaN written by a hostile peer (bypassing `encode`'s validation) is rejected on decode.
        let nan = VelocityCommand { agent: 3, tick: 9, v: f64::NAN, omega: 0.0 };
        let mut raw = vec![PROTOCOL_VERSION];
        raw.extend(bincode::serde::encode_to_vec(nan, config()).unwrap());
        assert!(matches!(decode::<VelocityCommand>(&raw), Err(CodecError::Invalid { field: "v", .. })));
        assert!(encode(&nan).is_err());

        // Unsorted frames are rejected too.
        let p = Pose { agent: 2, tick: 0, stamp: 0.0, x: 0.0, y: 0.0, theta: 0.0, v: 0.0, omega: 0.0 };
        let f = PoseFrame { tick: 0, stamp: 0.0, poses: vec![p, Pose { agent: 1, ..p }] };
        let mut raw = vec![PROTOCOL_VERSION];
        raw.extend(bincode::serde::encode_to_vec(&f, config()).unwrap());
        assert!(matches!(decode::<PoseFrame>(&raw), Err(CodecError::Invalid { field: "poses", .. })));
    }

    #[test]
    fn the_longest_frame_and_command_of_a_run_fit_its_bounds_exactly() {
        for n in [1u32, 2, 5, 20, 200] {
            // Every varint at its longest: the largest ids and ticks there are.
            let p = |a: u32| Pose {
                agent: u32::MAX - a,
                tick: u64::MAX,
                stamp: 1.5,
                x: 0.0,
                y: 0.0,
                theta: 0.0,
                v: 0.0,
                omega: 0.0,
            };
            let mut poses: Vec<Pose> = (0..n).map(p).collect();
            poses.reverse();
            let frame = PoseFrame { tick: u64::MAX, stamp: 0.0, poses };
            // The pose count is a short varint here; the bound allows for the longest.
            let len = encode(&FrameMsg { run: u64::MAX, frame }).unwrap().len();
            assert_eq!(len + 8, max_frame_len(n), "{n} poses");
            let agent = u32::MAX;
            let edges =
                (1..n).map(|k| AttentionEdge { neighbour: u32::MAX - k, weight: 1.0, feedback: 0.25 }).collect();
            let stmd = StmdReport {
                peak_flow: 1.0,
                bearing: 0.5,
                candidate: Some(u32::MAX - 1),
                target: Some(u32::MAX - 1),
                switched: true,
                tokens: 2.0,
            };
            let m = CmdMsg {
                run: u64::MAX,
                command: VelocityCommand { agent, tick: u64::MAX, v: 0.1, omega: 0.2 },
                attention: Some(AttentionReport { agent, tick: u64::MAX, edges, stmd: Some(stmd) }),
            };
            let len = encode(&m).unwrap().len();
            assert_eq!(len + 8, max_cmd_len(n), "{n} agents");
        }
    }

    #[test]
    fn a_command_whose_report_is_of_another_agent_or_tick_is_invalid() {
        let report = AttentionReport { agent: 3, tick: 9, edges: vec![], stmd: None };
        let command = VelocityCommand { agent: 3, tick: 9, v: 0.1, omega: 0.0 };
        assert!(encode(&CmdMsg { run: 1, command, attention: Some(report.clone()) }).is_ok());
        for bad in [AttentionReport { agent: 4, ..report.clone() }, AttentionReport { tick: 8, ..report }] {
            let m = CmdMsg { run: 1, command, attention: Some(bad) };
            let mut raw = vec![PROTOCOL_VERSION];
            raw.extend(bincode::serde::encode_to_vec(&m, config()).unwrap());
            assert!(matches!(decode::<CmdMsg>(&raw), Err(CodecError::Invalid { field: "attention", .. })));
        }
        let stop = CmdMsg::stop(5, 3, 10);
        assert_eq!(decode::<CmdMsg>(&encode(&stop).unwrap()).unwrap(), stop);
        assert!(stop.attention.is_none() && stop.command.v == 0.0 && stop.command.omega == 0.0);
    }

    #[test]
    fn drop_counts_round_trip_and_bad_ones_are_rejected() {
        let mut d = crate::drops::Drops::default();
        d.count("frame", "decode");
        d.count("frame", "decode");
        d.count("attention", "id-mismatch");
        let c = DropCounts::from(&d);
        assert_eq!(c.counts, [("attention/id-mismatch".to_owned(), 1), ("frame/decode".to_owned(), 2)]);
        assert_eq!(decode::<DropCounts>(&encode(&c).unwrap()).unwrap(), c);
        assert_eq!(decode::<DropCounts>(&encode(&DropCounts::default()).unwrap()).unwrap(), DropCounts::default());
        let raw = |c: &DropCounts| {
            let mut b = vec![PROTOCOL_VERSION];
            b.extend(bincode::serde::encode_to_vec(c, config()).unwrap());
            b
        };
        let bad = [
            DropCounts { counts: vec![("b".into(), 1), ("a".into(), 1)] },
            DropCounts { counts: vec![("a".into(), 1), ("a".into(), 2)] },
            DropCounts { counts: vec![(String::new(), 1)] },
            DropCounts { counts: vec![("x y".into(), 1)] },
            DropCounts { counts: vec![("\u{1b}[2J".into(), 1)] },
            DropCounts { counts: vec![("x".repeat(65), 1)] },
            DropCounts { counts: (0..257).map(|i| (format!("k{i:04}"), 1)).collect() },
        ];
        for c in &bad {
            assert!(encode(c).is_err(), "{c:?}");
            assert!(matches!(decode::<DropCounts>(&raw(c)), Err(CodecError::Invalid { field: "counts", .. })), "{c:?}");
        }
    }
}
