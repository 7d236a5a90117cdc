//! ROS 2 messages the Turtlebot relay speaks (`nav_msgs/msg/Odometry`, `geometry_msgs/msg/Twist`,
//! `geometry_msgs/msg/TwistStamped`), their CDR encoding, and rmw_zenoh's sample attachment.
//!
//! A ROS 2 sample on Zenoh (zenoh-bridge-ros2dds or rmw_zenoh) is a 4-byte encapsulation header
//! followed by the CDR body. `cdr-encoding` writes and reads the body only: the header is added
//! and checked here (`00 01 00 00`, little-endian CDR, is written; little- and big-endian CDR are
//! read). Alignment is relative to the start of the body, as ROS 2 does.
//!
//! Decoding never panics and never allocates more than the payload: the payload size is capped
//! ([`MAX_CDR_PAYLOAD`]), and `cdr-encoding` compares every string length with the bytes left
//! before it borrows them (checked by the tests with a `u32::MAX` length). Strings must carry
//! their NUL terminator and be UTF-8 without interior NULs; every number must be finite.

use std::fmt;

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize};
use stmr_proto::Invalid;

/// Largest ROS payload accepted (an Odometry with short frame ids is about 700 bytes).
pub const MAX_CDR_PAYLOAD: usize = 64 * 1024;
/// Longest frame id accepted (bytes, terminator excluded).
pub const MAX_STRING: usize = 1024;

/// The encapsulation header this module writes: CDR, little-endian, no options.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
const CDR_BE_ID: [u8; 2] = [0x00, 0x00];
const CDR_LE_ID: [u8; 2] = [0x00, 0x01];

/// DDS type names, as rmw_zenoh puts them in key expressions.
pub const ODOMETRY_DDS: &str = "nav_msgs::msg::dds_::Odometry_";
pub const TWIST_DDS: &str = "geometry_msgs::msg::dds_::Twist_";
pub const TWIST_STAMPED_DDS: &str = "geometry_msgs::msg::dds_::TwistStamped_";

/// RIHS01 type hashes of ROS 2 Jazzy (the same in Kilted and Rolling for these types), as
/// `ros2 topic info -v` prints them. Humble has no type hashes: its rmw_zenoh uses
/// `TypeHashNotSupported` — set the hash in the fleet file for such robots.
pub const ODOMETRY_HASH: &str = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0";
pub const TWIST_HASH: &str = "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a";
pub const TWIST_STAMPED_HASH: &str = "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64";

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// A time from seconds (saturating outside the i32 range; `nanosec` < 10⁹).
    #[must_use]
    pub fn from_secs_f64(t: f64) -> Self {
        if !t.is_finite() {
            return Self::default();
        }
        let sec = t.floor();
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let nanosec = (((t - sec) * 1e9).round() as u32).min(999_999_999);
        #[allow(clippy::cast_possible_truncation)]
        let sec = sec.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        Self { sec, nanosec }
    }

    /// Seconds as f64.
    #[must_use]
    pub fn as_secs_f64(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    #[serde(deserialize_with = "ros_string")]
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3` (and `Point`, which has the same layout).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

impl Quaternion {
    /// Rotation by `yaw` about +z.
    #[must_use]
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self { x: 0.0, y: 0.0, z: s, w: c }
    }

    /// Heading about +z (rad, in (−π, π]) of the rotation, for any non-zero quaternion
    /// (it need not be normalised): the yaw of the ZYX Euler decomposition.
    #[must_use]
    pub fn yaw(&self) -> f64 {
        let Self { x, y, z, w } = *self;
        let yaw = (2.0 * (w * z + x * y)).atan2(w * w + x * x - y * y - z * z);
        stmr_proto::wrap_angle(yaw)
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// A row-major 6×6 covariance (`float64[36]`, written without a length, as CDR arrays are).
pub type Covariance = [[f64; 6]; 6];

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

impl Twist {
    /// A planar command: forward `v` (m/s), turn rate `omega` (rad/s).
    #[must_use]
    pub fn planar(v: f64, omega: f64) -> Self {
        Self { linear: Vector3 { x: v, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: omega } }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    #[serde(deserialize_with = "ros_string")]
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

/// Why a ROS payload was rejected.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum RosError {
    #[error("payload of {len} bytes is shorter than the 4-byte encapsulation header")]
    NoHeader { len: usize },
    #[error("encapsulation header {found:02x?} is not CDR (00 00 or 00 01)")]
    Header { found: [u8; 2] },
    #[error("payload of {len} bytes exceeds the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
    #[error("{kind}: truncated (a length or field runs past the end of the payload)")]
    Truncated { kind: &'static str },
    #[error("{kind}: decode failed: {reason}")]
    Decode { kind: &'static str, reason: String },
    #[error("{kind}: {extra} trailing bytes after the message")]
    Trailing { kind: &'static str, extra: usize },
    #[error("{kind}: field `{field}`: {reason}")]
    Invalid { kind: &'static str, field: &'static str, reason: String },
    #[error("{kind}: encode failed: {reason}")]
    Encode { kind: &'static str, reason: String },
    #[error("rmw_zenoh attachment: {0}")]
    Attachment(String),
}

impl RosError {
    /// A short stable label, for drop counters.
    #[must_use]
    pub fn label(&self) -> &'static str {
        match self {
            Self::NoHeader { .. } => "no-header",
            Self::Header { .. } => "header",
            Self::TooLarge { .. } => "too-large",
            Self::Truncated { .. } => "truncated",
            Self::Decode { .. } => "decode",
            Self::Trailing { .. } => "trailing",
            Self::Invalid { .. } => "invalid",
            Self::Encode { .. } => "encode",
            Self::Attachment(_) => "attachment",
        }
    }
}

/// A ROS message this module encodes and decodes.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> {
    /// ROS type name, e.g. `nav_msgs/msg/Odometry`.
    const TYPE: &'static str;
    /// DDS type name used in rmw_zenoh keys.
    const DDS: &'static str;
    /// RIHS01 hash of ROS 2 Jazzy.
    const HASH: &'static str;
    /// Semantic checks: every number finite, strings bounded. `Err(Invalid::new(field, reason))`.
    fn validate(&self) -> Result<(), Invalid>;
}

fn finite(field: &'static str, xs: &[f64]) -> Result<(), Invalid> {
    match xs.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(Invalid::new(field, format!("{x} is not finite"))),
        None => Ok(()),
    }
}

fn twist_ok(t: &Twist, field: &'static str) -> Result<(), Invalid> {
    finite(field, &[t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])
}

impl RosMessage for Twist {
    const TYPE: &'static str = "geometry_msgs/msg/Twist";
    const DDS: &'static str = TWIST_DDS;
    const HASH: &'static str = TWIST_HASH;
    fn validate(&self) -> Result<(), Invalid> {
        twist_ok(self, "twist")
    }
}

impl RosMessage for TwistStamped {
    const TYPE: &'static str = "geometry_msgs/msg/TwistStamped";
    const DDS: &'static str = TWIST_STAMPED_DDS;
    const HASH: &'static str = TWIST_STAMPED_HASH;
    fn validate(&self) -> Result<(), Invalid> {
        twist_ok(&self.twist, "twist")
    }
}

impl RosMessage for Odometry {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";
    const DDS: &'static str = ODOMETRY_DDS;
    const HASH: &'static str = ODOMETRY_HASH;
    fn validate(&self) -> Result<(), Invalid> {
        let p = &self.pose.pose;
        finite("pose.pose.position", &[p.position.x, p.position.y, p.position.z])?;
        let q = p.orientation;
        finite("pose.pose.orientation", &[q.x, q.y, q.z, q.w])?;
        let norm2 = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
        if !(norm2 > 1e-6 && norm2.is_finite()) {
            return Err(Invalid::new(
                "pose.pose.orientation",
                format!("quaternion of squared norm {norm2} has no heading"),
            ));
        }
        finite("pose.covariance", self.pose.covariance.as_flattened())?;
        twist_ok(&self.twist.twist, "twist.twist")?;
        finite("twist.covariance", self.twist.covariance.as_flattened())
    }
}

/// A CDR string read as its raw bytes (length, bytes, NUL), so a missing terminator, an
/// interior NUL or bad UTF-8 is an error rather than a warning.
fn ros_string<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    struct V;
    impl Visitor<'_> for V {
        type Value = String;
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("a NUL-terminated UTF-8 CDR string")
        }
        fn visit_bytes<E: de::Error>(self, b: &[u8]) -> Result<String, E> {
            let Some((&0, body)) = b.split_last() else {
                return Err(E::custom("string without its NUL terminator"));
            };
            if body.len() > MAX_STRING {
                return Err(E::custom(format!("string of {} bytes exceeds {MAX_STRING}", body.len())));
            }
            if body.contains(&0) {
                return Err(E::custom("string with an interior NUL"));
            }
            std::str::from_utf8(body).map(str::to_owned).map_err(|e| E::custom(format!("string is not UTF-8: {e}")))
        }
        // Text formats (TOML test vectors, fleet files) hand over the string itself.
        fn visit_str<E: de::Error>(self, s: &str) -> Result<String, E> {
            if s.len() > MAX_STRING || s.contains('\0') {
                return Err(E::custom("string too long or with a NUL"));
            }
            Ok(s.to_owned())
        }
    }
    d.deserialize_bytes(V)
}

/// Encode `msg` as a ROS 2 payload: `00 01 00 00` then little-endian CDR.
pub fn encode_cdr<M: RosMessage>(msg: &M) -> Result<Vec<u8>, RosError> {
    msg.validate().map_err(|Invalid { field, reason }| RosError::Invalid { kind: M::TYPE, field, reason })?;
    let body = cdr_encoding::to_vec::<M, byteorder::LittleEndian>(msg)
        .map_err(|e| RosError::Encode { kind: M::TYPE, reason: e.to_string() })?;
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decode and validate a ROS 2 payload (encapsulation header + CDR). Up to 3 zero bytes of
/// padding after the message are accepted (DDS pads serialized payloads to 4 bytes).
pub fn decode_cdr<M: RosMessage>(bytes: &[u8]) -> Result<M, RosError> {
    if bytes.len() < 4 {
        return Err(RosError::NoHeader { len: bytes.len() });
    }
    if bytes.len() > MAX_CDR_PAYLOAD {
        return Err(RosError::TooLarge { len: bytes.len(), max: MAX_CDR_PAYLOAD });
    }
    let (header, body) = bytes.split_at(4);
    let id = [header[0], header[1]];
    let result = match id {
        CDR_LE_ID => cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(body),
        CDR_BE_ID => cdr_encoding::from_bytes::<M, byteorder::BigEndian>(body),
        _ => return Err(RosError::Header { found: id }),
    };
    let (msg, used) = result.map_err(|e| match e {
        cdr_encoding::Error::Eof => RosError::Truncated { kind: M::TYPE },
        other => RosError::Decode { kind: M::TYPE, reason: other.to_string() },
    })?;
    let rest = body.get(used..).unwrap_or_default();
    if rest.len() > 3 || rest.iter().any(|&b| b != 0) {
        return Err(RosError::Trailing { kind: M::TYPE, extra: rest.len() });
    }
    msg.validate().map_err(|Invalid { field, reason }| RosError::Invalid { kind: M::TYPE, field, reason })?;
    Ok(msg)
}

/// Size of a ROS 2 GID in rmw_zenoh (`RMW_GID_STORAGE_SIZE`, Iron and later).
pub const GID_SIZE: usize = 16;

/// The GID of publisher `publisher` of a session whose Zenoh id is `session` (16 bytes, little
/// endian): the session id with its last four bytes XORed with the publisher's number, so the
/// publishers of one session have distinct GIDs, and sessions do not share any.
#[must_use]
pub fn publisher_gid(session: [u8; 16], publisher: u32) -> [u8; GID_SIZE] {
    let mut gid = session;
    for (g, p) in gid[GID_SIZE - 4..].iter_mut().zip(publisher.to_le_bytes()) {
        *g ^= p;
    }
    gid
}

/// The attachment rmw_zenoh puts on every sample and requires on every sample it takes: the
/// publisher's sequence number, its source timestamp (ns since the Unix epoch) and its GID,
/// serialized with zenoh-ext's format — two little-endian i64, then the GID as a sequence
/// (LEB128 length 16, then 16 bytes): 33 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RmwAttachment {
    pub sequence_number: i64,
    pub source_timestamp: i64,
    pub source_gid: [u8; GID_SIZE],
}

/// Length of an encoded [`RmwAttachment`].
pub const ATTACHMENT_LEN: usize = 8 + 8 + 1 + GID_SIZE;

impl RmwAttachment {
    #[must_use]
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(ATTACHMENT_LEN);
        out.extend_from_slice(&self.sequence_number.to_le_bytes());
        out.extend_from_slice(&self.source_timestamp.to_le_bytes());
        #[allow(clippy::cast_possible_truncation)] // 16 < 128: one LEB128 byte
        out.push(GID_SIZE as u8);
        out.extend_from_slice(&self.source_gid);
        out
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, RosError> {
        if bytes.len() != ATTACHMENT_LEN {
            return Err(RosError::Attachment(format!("{} bytes, expected {ATTACHMENT_LEN}", bytes.len())));
        }
        let i64_at = |at: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[at..at + 8]);
            i64::from_le_bytes(b)
        };
        if usize::from(bytes[16]) != GID_SIZE {
            return Err(RosError::Attachment(format!("GID length {}, expected {GID_SIZE}", bytes[16])));
        }
        let mut source_gid = [0u8; GID_SIZE];
        source_gid.copy_from_slice(&bytes[17..]);
        Ok(Self { sequence_number: i64_at(0), source_timestamp: i64_at(8), source_gid })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn publisher_gids_are_distinct_per_publisher_and_per_session() {
        let a = [7u8; 16];
        let mut b = a;
        b[0] = 8;
        let gids: Vec<_> = (0..1000).map(|p| publisher_gid(a, p)).collect();
        let mut sorted = gids.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), gids.len());
        assert_eq!(publisher_gid(a, 0), a, "publisher 0 carries the session id itself");
        assert!((0..1000).all(|p| publisher_gid(b, p)[0] == 8 && publisher_gid(a, p)[0] == 7));
        assert_eq!(publisher_gid(a, 0x0102_0304)[12..], [7 ^ 4, 7 ^ 3, 7 ^ 2, 7 ^ 1]);
    }

    fn odom(frame: &str, child: &str) -> Odometry {
        let mut m = Odometry {
            header: Header { stamp: Time { sec: 12, nanosec: 345 }, frame_id: frame.into() },
            child_frame_id: child.into(),
            ..Default::default()
        };
        m.pose.pose.position = Vector3 { x: 1.5, y: -2.25, z: 0.0 };
        m.pose.pose.orientation = Quaternion::from_yaw(0.7);
        m.twist.twist = Twist::planar(0.11, -0.3);
        m.pose.covariance[0][0] = 1e-3;
        m
    }

    #[test]
    fn round_trips_and_header() {
        for (f, c) in [("", ""), ("o", "b"), ("odom", "base_footprint"), ("abcde", "x")] {
            let m = odom(f, c);
            let b = encode_cdr(&m).unwrap();
            assert_eq!(b[..4], CDR_LE_HEADER);
            assert_eq!(decode_cdr::<Odometry>(&b).unwrap(), m);
        }
        let t = TwistStamped {
            header: Header { stamp: Time::from_secs_f64(3.25), frame_id: "b".into() },
            twist: Twist::planar(0.2, 1.0),
        };
        assert_eq!(decode_cdr::<TwistStamped>(&encode_cdr(&t).unwrap()).unwrap(), t);
        let b = encode_cdr(&Twist::planar(0.1, 0.5)).unwrap();
        assert_eq!(b.len(), 52);
    }

    #[test]
    fn yaw_of_quaternions() {
        for i in -31..=31 {
            let a = f64::from(i) * 0.1;
            assert!((Quaternion::from_yaw(a).yaw() - stmr_proto::wrap_angle(a)).abs() < 1e-12, "{a}");
            // Not normalised: same heading.
            let q = Quaternion::from_yaw(a);
            let q2 = Quaternion { x: q.x * 3.0, y: q.y * 3.0, z: q.z * 3.0, w: q.w * 3.0 };
            assert!((q2.yaw() - stmr_proto::wrap_angle(a)).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_payloads_are_typed_errors() {
        let good = encode_cdr(&odom("odom", "base_footprint")).unwrap();
        for cut in 0..good.len() {
            let e = decode_cdr::<Odometry>(&good[..cut]).unwrap_err();
            assert!(matches!(e.label(), "no-header" | "truncated"), "cut {cut}: {e}");
        }
        let mut wrong = good.clone();
        wrong[1] = 7;
        assert_eq!(decode_cdr::<Odometry>(&wrong).unwrap_err().label(), "header");
        let mut trailing = good.clone();
        trailing.extend([0, 0, 0, 0]);
        assert_eq!(decode_cdr::<Odometry>(&trailing).unwrap_err().label(), "trailing");
        let mut padded = good.clone();
        padded.extend([0, 0]);
        assert!(decode_cdr::<Odometry>(&padded).is_ok());
        // A hostile frame_id length: u32::MAX right after the 8-byte stamp.
        let mut hostile = good.clone();
        hostile[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(decode_cdr::<Odometry>(&hostile).unwrap_err().label(), "truncated");
        // Terminator replaced: rejected, not warned about.
        let mut noterm = encode_cdr(&odom("odom", "b")).unwrap();
        noterm[16 + 4] = b'x';
        assert_eq!(decode_cdr::<Odometry>(&noterm).unwrap_err().label(), "decode");
        // NaN position (x is the first f64 after the strings).
        let mut m = odom("odom", "b");
        m.pose.pose.position.x = f64::NAN;
        assert_eq!(encode_cdr(&m).unwrap_err().label(), "invalid");
        let mut raw = CDR_LE_HEADER.to_vec();
        raw.extend(cdr_encoding::to_vec::<Odometry, byteorder::LittleEndian>(&m).unwrap());
        let e = decode_cdr::<Odometry>(&raw).unwrap_err();
        assert!(matches!(e, RosError::Invalid { field: "pose.pose.position", .. }), "{e}");
        let mut z = odom("odom", "b");
        z.pose.pose.orientation = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 };
        assert!(encode_cdr(&z).is_err());
        assert_eq!(decode_cdr::<Twist>(&vec![0; MAX_CDR_PAYLOAD + 1]).unwrap_err().label(), "too-large");
    }

    #[test]
    fn big_endian_cdr_is_read() {
        let m = Twist::planar(0.1, -0.5);
        let mut b = vec![0, 0, 0, 0];
        b.extend(cdr_encoding::to_vec::<Twist, byteorder::BigEndian>(&m).unwrap());
        assert_eq!(decode_cdr::<Twist>(&b).unwrap(), m);
    }

    #[test]
    fn attachment_layout() {
        let a = RmwAttachment { sequence_number: 7, source_timestamp: -2, source_gid: [9; GID_SIZE] };
        let b = a.encode();
        assert_eq!(b.len(), ATTACHMENT_LEN);
        assert_eq!(&b[..8], &7i64.to_le_bytes());
        assert_eq!(&b[8..16], &(-2i64).to_le_bytes());
        assert_eq!(b[16], 16);
        assert_eq!(RmwAttachment::decode(&b).unwrap(), a);
        assert!(RmwAttachment::decode(&b[..32]).is_err());
        let mut bad = b.clone();
        bad[16] = 15;
        assert!(RmwAttachment::decode(&bad).is_err());
    }

    #[test]
    fn time_conversion() {
        let t = Time::from_secs_f64(1.25);
        assert_eq!(t, Time { sec: 1, nanosec: 250_000_000 });
        assert!((t.as_secs_f64() - 1.25).abs() < 1e-12);
        assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(body in prop::collection::vec(any::<u8>(), 0..800), be in any::<bool>()) {
            let mut b = if be { vec![0, 0, 0, 0] } else { CDR_LE_HEADER.to_vec() };
            b.extend(body);
            if let Ok(m) = decode_cdr::<Odometry>(&b) { prop_assert!(m.validate().is_ok()); }
            let _ = decode_cdr::<Twist>(&b);
            let _ = decode_cdr::<TwistStamped>(&b);
            let _ = RmwAttachment::decode(&b);
        }

        #[test]
        fn mutated_odometry_never_panics(i in 0usize..400, v in any::<u8>()) {
            let mut b = encode_cdr(&odom("odom", "base_footprint")).unwrap();
            let n = b.len();
            b[i % n] = v;
            let _ = decode_cdr::<Odometry>(&b);
        }
    }
}
