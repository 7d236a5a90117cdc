//! Wire protocol of the STMR swarm: message types, key expressions, the codec, drop counters.
//!
//! Only the wire: everything here is pure data and pure functions, with no I/O and no Zenoh.
//! Scenario and fleet files live in `stmr-config`, ROS 2 messages in `stmr-ros2`, run
//! directories in `stmr-rundir` and the Zenoh helpers in `stmr-net`.

pub mod codec;
pub mod drops;
pub mod keys;
pub mod msg;
pub mod ticks;

pub use codec::{CodecError, Invalid, Message, decode, encode, max_cmd_len, max_frame_len};
pub use msg::*;

/// Wrap an angle to (−π, π].
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let r = (a + PI).rem_euclid(TAU) - PI;
    // rem_euclid maps onto [−π, π); move −π to +π so the interval is half-open at −π.
    if r <= -PI { r + TAU } else { r }
}

#[cfg(test)]
mod tests {
    use super::wrap_angle;
    use std::f64::consts::PI;

    #[test]
    fn wrap_is_in_half_open_interval_and_preserves_angle() {
        for i in -2000..2000 {
            let a = f64::from(i) * 0.0137;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / (2.0 * PI)).fract().abs() < 1e-9 || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9);
            assert!((a.sin() - w.sin()).abs() < 1e-9 && (a.cos() - w.cos()).abs() < 1e-9);
        }
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(3.0 * PI), PI);
    }
}
