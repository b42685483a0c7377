//! Plain message types that cross stage boundaries.
//!
//! All quantities are SI: metres, radians, seconds.

use serde::{Deserialize, Serialize};

/// A planar pose: position in metres and heading in radians, in the world frame (Z up).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// x position, metres.
    pub x: f64,
    /// y position, metres.
    pub y: f64,
    /// Heading about +Z, radians, in (-pi, pi].
    pub yaw: f64,
}

impl Pose2 {
    /// A pose from its parts.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Euclidean distance between the positions of two poses, metres.
    pub fn distance_to(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// A body-frame velocity command for a planar robot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VelocityCommand {
    /// Forward speed, m/s.
    pub linear_mps: f64,
    /// Turn rate about +Z, rad/s (positive turns left).
    pub angular_radps: f64,
}

/// Wheel angular-speed targets for a differential drive, rad/s (positive drives forward).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WheelCommand {
    /// Left wheel, rad/s.
    pub left_radps: f64,
    /// Right wheel, rad/s.
    pub right_radps: f64,
}

/// Accumulated wheel angles as measured by the encoders, radians.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WheelEncoders {
    /// Left wheel angle, radians, unwrapped (grows without bound when driving forward).
    pub left_rad: f64,
    /// Right wheel angle, radians, unwrapped.
    pub right_rad: f64,
}

/// Wraps an angle into (-pi, pi].
pub fn wrap_angle(angle: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    // `rem_euclid` without its `fmod` call where the quotient is 0 or -1 (every angle the
    // planners produce): `x % 2 pi` is `x` exactly when |x| < 2 pi.
    let mut a = if angle.abs() < two_pi {
        if angle < 0.0 { angle + two_pi } else { angle }
    } else {
        angle.rem_euclid(two_pi)
    };
    if a > std::f64::consts::PI {
        a -= two_pi;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(-0.5 - 2.0 * PI) + 0.5).abs() < 1e-12);
    }

    /// The `rem_euclid`-based definition the fast path must equal bit for bit.
    fn wrap_reference(angle: f64) -> f64 {
        let mut a = angle.rem_euclid(2.0 * PI);
        if a > PI {
            a -= 2.0 * PI;
        }
        a
    }

    #[test]
    fn wrap_angle_fast_path_is_bit_exact() {
        let tau = 2.0 * PI;
        let mut edges = vec![0.0, -0.0, PI, -PI, tau, -tau, 1e-300, -1e-300, 7.0, -7.0];
        for x in [PI, tau] {
            edges.extend([x.next_up(), x.next_down(), -x.next_up(), -x.next_down()]);
        }
        // A dense sweep over (-3 tau, 3 tau) with awkward steps.
        edges.extend((0..200_000).map(|i| -3.0 * tau + f64::from(i) * 0.000_094_247_779_6));
        for a in edges {
            assert_eq!(
                wrap_angle(a).to_bits(),
                wrap_reference(a).to_bits(),
                "{a:e}"
            );
        }
        assert!(wrap_angle(f64::NAN).is_nan());
    }
}
