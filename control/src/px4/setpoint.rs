//! The messages the PX4-like cascade passes between its stages, and the one NED conversion.
//!
//! Frames: everything in this module tree is in roboloop's world frame (X east/forward,
//! Y north/left, Z up) with a body frame X forward, Y left, Z up (FLU). PX4 itself works in
//! NED with an FRD body frame; the only place where NED enters is an offboard setpoint
//! written like MAVLink's SET_POSITION_TARGET_LOCAL_NED, converted by [`world_from_ned`].
//! The algorithms (PX4's PositionControl, AttitudeControl, RateControl) are frame-agnostic
//! vector algebra, so they are written here directly in the world frame with "up" for
//! PX4's "-down".

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Converts a vector from PX4's local NED frame (x north, y east, z down) to roboloop's
/// world frame (x east, y north, z up): `world = (ned.y, ned.x, -ned.z)`.
///
/// Headings convert as `yaw_world = pi/2 - yaw_ned` (NED yaw is clockwise from north, world
/// yaw counter-clockwise from east); see [`world_yaw_from_ned`].
pub fn world_from_ned(ned: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(ned.y, ned.x, -ned.z)
}

/// Converts a NED heading (clockwise from north, rad) to a world heading (counter-clockwise
/// from east, rad), wrapped to (-pi, pi]. Yaw *rates* only change sign.
pub fn world_yaw_from_ned(yaw_ned_rad: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_ned_rad)
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let a = (angle_rad + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if a <= -std::f64::consts::PI {
        a + two_pi
    } else {
        a
    }
}

/// What the flight stack measures each rate-loop step (an estimator's output).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    /// Position in the world frame, m.
    pub position_m: Vector3<f64>,
    /// Velocity in the world frame, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Attitude, `world_from_body` (body FLU).
    pub attitude: UnitQuaternion<f64>,
    /// Body angular rate (gyro), rad/s, body FLU.
    pub body_rate_radps: Vector3<f64>,
}

impl Default for VehicleState {
    fn default() -> Self {
        Self {
            position_m: Vector3::zeros(),
            velocity_mps: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rate_radps: Vector3::zeros(),
        }
    }
}

impl VehicleState {
    /// Heading: yaw of the body X axis about world Z, rad.
    pub fn yaw_rad(&self) -> f64 {
        let x = self.attitude * Vector3::x();
        x.y.atan2(x.x)
    }

    /// Whether every number is finite (checked at stage boundaries).
    pub fn is_finite(&self) -> bool {
        self.position_m.iter().all(|v| v.is_finite())
            && self.velocity_mps.iter().all(|v| v.is_finite())
            && self.attitude.coords.iter().all(|v| v.is_finite())
            && self.body_rate_radps.iter().all(|v| v.is_finite())
    }
}

/// PX4's `trajectory_setpoint`: what the position controller tracks, in the world frame.
///
/// `None` is PX4's NaN: that part is not controlled. Position with velocity is position
/// control with velocity feed-forward (NaN components of a position are not controlled,
/// as in PX4, so `(NaN, NaN, z)` with a velocity is velocity control at a held altitude); velocity alone is velocity control; acceleration is
/// added as feed-forward (or alone, direct acceleration control).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySetpoint {
    /// Position, m.
    pub position_m: Option<Vector3<f64>>,
    /// Velocity (feed-forward if a position is given), m/s.
    pub velocity_mps: Option<Vector3<f64>>,
    /// Acceleration feed-forward, m/s^2.
    pub acceleration_mps2: Option<Vector3<f64>>,
    /// Heading, rad (world, counter-clockwise from +X).
    pub yaw_rad: Option<f64>,
    /// Heading rate, rad/s (used when `yaw_rad` is `None`; feed-forward otherwise).
    pub yaw_rate_radps: Option<f64>,
}

/// The attitude loop's input: PX4's `vehicle_attitude_setpoint`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttitudeSetpoint {
    /// Desired attitude, `world_from_body`.
    pub attitude: UnitQuaternion<f64>,
    /// Collective normalised thrust along body +Z, 0..1.
    pub thrust: f64,
    /// Yaw-rate feed-forward about world Z, rad/s.
    pub yaw_rate_ff_radps: f64,
}

impl Default for AttitudeSetpoint {
    fn default() -> Self {
        Self {
            attitude: UnitQuaternion::identity(),
            thrust: 0.0,
            yaw_rate_ff_radps: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ned_north_is_world_y_and_down_is_minus_z() {
        let w = world_from_ned(Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(w, Vector3::new(2.0, 1.0, -3.0));
        assert!((world_yaw_from_ned(0.0) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(world_yaw_from_ned(std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn wrap_stays_in_range() {
        for k in -20..20 {
            let a = wrap_pi(k as f64 * 0.7);
            assert!(a > -std::f64::consts::PI && a <= std::f64::consts::PI);
            assert!(
                ((k as f64 * 0.7 - a) / (2.0 * std::f64::consts::PI))
                    .fract()
                    .abs()
                    < 1e-9
                    || ((k as f64 * 0.7 - a) / (2.0 * std::f64::consts::PI))
                        .fract()
                        .abs()
                        > 1.0 - 1e-9
            );
        }
    }
}
