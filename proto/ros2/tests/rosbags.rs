//! Our CDR against an established ROS 2 serializer: `vectors/ros_cdr.toml` holds messages and
//! the bytes the `rosbags` Python package wrote for them (`vectors/gen_ros_vectors.py`). Our
//! encoder must write exactly those bytes and our decoder must read them back to the same
//! values; and the generator, run with the pinned rosbags, must still print the file.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use std::path::PathBuf;

use serde::Deserialize;
use stmr_ros2::{Odometry, RosMessage, Twist, TwistStamped, decode_cdr, encode_cdr};

#[derive(Debug, Deserialize)]
struct Vector<M> {
    name: String,
    hex: String,
    msg: M,
}

#[derive(Debug, Deserialize)]
struct Vectors {
    odometry: Vec<Vector<Odometry>>,
    twist: Vec<Vector<Twist>>,
    twist_stamped: Vec<Vector<TwistStamped>>,
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/vectors")
}

fn unhex(s: &str) -> Vec<u8> {
    assert!(s.len().is_multiple_of(2));
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn check<M: RosMessage + PartialEq + std::fmt::Debug>(vectors: &[Vector<M>]) -> usize {
    for v in vectors {
        let theirs = unhex(&v.hex);
        let ours = encode_cdr(&v.msg).unwrap();
        assert_eq!(ours, theirs, "{} {}: our encoding differs from rosbags'", M::TYPE, v.name);
        let back: M = decode_cdr(&theirs).unwrap_or_else(|e| panic!("{} {}: {e}", M::TYPE, v.name));
        assert_eq!(back, v.msg, "{} {}", M::TYPE, v.name);
    }
    vectors.len()
}

#[test]
fn our_cdr_is_byte_identical_to_rosbags_both_ways() {
    let text = std::fs::read_to_string(dir().join("ros_cdr.toml")).unwrap();
    let v: Vectors = toml::from_str(&text).unwrap();
    assert!(check(&v.odometry) >= 8);
    assert!(check(&v.twist) >= 3);
    assert!(check(&v.twist_stamped) >= 6);
    // Every string length that matters for alignment is covered.
    for n in [0, 1, 3, 4, 5, 17] {
        assert!(v.odometry.iter().any(|o| o.msg.header.frame_id.len() == n), "frame_id of {n}");
        assert!(v.odometry.iter().any(|o| o.msg.child_frame_id.len() == n), "child_frame_id of {n}");
        assert!(v.twist_stamped.iter().any(|o| o.msg.header.frame_id.len() == n), "stamped frame_id of {n}");
    }
}

#[test]
fn the_generator_still_prints_the_committed_vectors() {
    let o = std::process::Command::new(stmr_tests::python()).arg(dir().join("gen_ros_vectors.py")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let committed = std::fs::read_to_string(dir().join("ros_cdr.toml")).unwrap();
    assert!(String::from_utf8(o.stdout).unwrap() == committed, "rosbags now writes other bytes: regenerate and review");
}
