//! Wire protocol of the STMR swarm: message types, key expressions, the codec, drop counters.
//!
//! Only the wire: everything here is pure data and pure functions, with no I/O and no Zenoh.
//! Scenario and fleet files live in `stmr-config`, ROS 2 messages in `stmr-ros2`, run
//! directories in `stmr-rundir` and the Zenoh helpers in `stmr-net`.

pub mod codec;
pub mod drops;
pub mod keys;
pub mod msg;
pub mod near;
pub mod ticks;

pub use codec::{CodecError, Invalid, Message, decode, encode, max_cmd_len, max_frame_len};
pub use msg::*;
pub use near::{Neighbourhoods, within};

/// Wrap an angle to (−π, π].
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let y = a + PI;
    // Within a turn of the interval (sums and differences of wrapped angles), y mod 2π is
    // what `rem_euclid` computes, without its `fmod` call: for 2π ≤ y < 4π, y − 2π is exact
    // (Sterbenz), and for −2π < y < 0, `fmod` returns y and `rem_euclid` adds 2π.
    let m = if (0.0..TAU).contains(&y) {
        y
    } else if (TAU..2.0 * TAU).contains(&y) {
        y - TAU
    } else if y > -TAU && y < 0.0 {
        y + TAU
    } else {
        y.rem_euclid(TAU)
    };
    let r = m - PI;
    // rem_euclid maps onto [−π, π); move −π to +π so the interval is half-open at −π.
    if r <= -PI { r + TAU } else { r }
}

/// A sequence of wrapped angles unwrapped: each step taken as the difference in (−π, π], so a
/// heading that turns on keeps growing instead of jumping at ±π.
#[must_use]
pub fn unwrap_angles(angles: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(angles.len());
    let Some(&first) = angles.first() else {
        return out;
    };
    let mut acc = first;
    out.push(acc);
    for w in angles.windows(2) {
        acc += wrap_angle(w[1] - w[0]);
        out.push(acc);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::wrap_angle;
    use std::f64::consts::PI;

    /// The reference: the remainder by `rem_euclid` alone.
    fn wrap_by_rem_euclid(a: f64) -> f64 {
        use std::f64::consts::TAU;
        if a > -PI && a <= PI {
            return a;
        }
        let r = (a + PI).rem_euclid(TAU) - PI;
        if r <= -PI { r + TAU } else { r }
    }

    #[test]
    fn the_shortcut_within_a_turn_is_bit_identical_to_rem_euclid() {
        use std::f64::consts::TAU;
        let mut edges =
            vec![-3.0 * PI, -2.0 * PI, -PI, PI, 2.0 * PI, 3.0 * PI, -TAU - PI, TAU + PI, 0.0, -0.0, 1e300, -1e300];
        for e in edges.clone() {
            edges.extend([e.next_up(), e.next_down(), e.next_up().next_up(), e.next_down().next_down()]);
        }
        // A deterministic spread over ±5π, dense near the seams.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let u = (x >> 11) as f64 / (1u64 << 53) as f64;
            edges.push((u - 0.5) * 10.0 * PI);
        }
        for a in edges {
            assert_eq!(wrap_angle(a).to_bits(), wrap_by_rem_euclid(a).to_bits(), "{a:e}");
        }
        assert!(wrap_angle(f64::NAN).is_nan());
    }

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
