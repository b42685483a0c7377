//! Thrust vector + yaw -> attitude setpoint, and PX4's quaternion attitude P controller.
//!
//! [`attitude_setpoint`] is PX4's `ControlMath::thrustToAttitude` / `bodyzToAttitude`: body Z
//! along the thrust vector, body X as close to the desired heading as that allows.
//!
//! [`AttitudeController::update`] follows PX4's AttitudeControl.cpp: first the *reduced*
//! attitude (the shortest rotation that aligns the thrust axis, ignoring yaw), then the yaw
//! part of the full setpoint mixed back in with weight `MC_YAW_WEIGHT`, so that a large yaw
//! error never steals authority from roll and pitch. The error `2 * imag(q^-1 q_d)` times the
//! P gains (yaw gain divided by the yaw weight, as PX4 does, so small yaw errors see
//! `MC_YAW_P`) gives a body-rate setpoint, plus the yaw-rate feed-forward, limited to
//! `MC_*RATE_MAX`. Input: measured attitude; output: body rates, rad/s (FLU).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::params::Px4Params;
use super::setpoint::AttitudeSetpoint;

/// Attitude setpoint from a normalised world-frame thrust vector and a heading.
///
/// A zero thrust vector keeps the body level. The heading is counter-clockwise from +X.
pub fn attitude_setpoint(
    thrust: Vector3<f64>,
    yaw_rad: f64,
    yaw_rate_ff_radps: f64,
) -> AttitudeSetpoint {
    let magnitude = thrust.norm();
    let body_z = if magnitude > 1e-9 {
        thrust / magnitude
    } else {
        Vector3::z()
    };
    let y_c = Vector3::new(-yaw_rad.sin(), yaw_rad.cos(), 0.0);
    let mut body_x = y_c.cross(&body_z);
    if body_x.norm() < 1e-9 {
        // Thrust horizontal along the heading's left axis: any X perpendicular to Z will do.
        body_x = Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0)
            .cross(&body_z)
            .cross(&body_z)
            * -1.0;
    }
    let body_x = body_x.normalize();
    let body_y = body_z.cross(&body_x);
    let rotation = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
        body_x, body_y, body_z,
    ]));
    AttitudeSetpoint {
        attitude: UnitQuaternion::from_rotation_matrix(&rotation),
        thrust: magnitude,
        yaw_rate_ff_radps,
    }
}

/// The quaternion attitude P controller (stateless apart from its gains).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AttitudeController {
    gain: Vector3<f64>,
    yaw_weight: f64,
    rate_limit_radps: Vector3<f64>,
}

impl AttitudeController {
    /// Gains, yaw weight and rate limits from the PX4 parameters.
    pub fn new(params: &Px4Params) -> Self {
        let yaw_weight = params.mc_yaw_weight.clamp(0.0, 1.0);
        let mut gain = Vector3::new(params.mc_roll_p, params.mc_pitch_p, params.mc_yaw_p);
        // PX4: compensate for the yaw weight rescaling the output.
        if yaw_weight > 1e-4 {
            gain.z /= yaw_weight;
        }
        Self {
            gain,
            yaw_weight,
            rate_limit_radps: Vector3::new(
                params.mc_rollrate_max.to_radians(),
                params.mc_pitchrate_max.to_radians(),
                params.mc_yawrate_max.to_radians(),
            ),
        }
    }

    /// Body-rate limits, rad/s.
    pub fn rate_limit_radps(&self) -> Vector3<f64> {
        self.rate_limit_radps
    }

    /// Body-rate setpoint (FLU, rad/s) that turns `attitude` towards `setpoint`.
    pub fn update(
        &self,
        attitude: &UnitQuaternion<f64>,
        setpoint: &AttitudeSetpoint,
    ) -> Vector3<f64> {
        let q = attitude;
        let qd = setpoint.attitude;
        let e_z = q * Vector3::z();
        let e_z_d = qd * Vector3::z();
        // Reduced attitude: shortest rotation of the thrust axis, in the world frame.
        let qd_red = match UnitQuaternion::rotation_between(&e_z, &e_z_d) {
            Some(r) if r.i.abs() <= 1.0 - 1e-5 && r.j.abs() <= 1.0 - 1e-5 => r * q,
            // Thrust axes opposite: fall back to the full attitude.
            _ => qd,
        };
        // Mix in the yaw part with the yaw weight.
        let q_mix = canonical(*(qd_red.inverse() * qd).quaternion());
        let w = q_mix.w.clamp(-1.0, 1.0);
        let k = q_mix.k.clamp(-1.0, 1.0);
        let yaw_part = Quaternion::new(
            (self.yaw_weight * w.acos()).cos(),
            0.0,
            0.0,
            (self.yaw_weight * k.asin()).sin(),
        );
        let qd_mixed = qd_red * UnitQuaternion::new_normalize(yaw_part);
        let qe = canonical(*(q.inverse() * qd_mixed).quaternion());
        let eq = 2.0 * qe.imag();
        let mut rate_sp = eq.component_mul(&self.gain);
        // Yaw-rate feed-forward about world Z, expressed in the body frame.
        rate_sp += (q.inverse() * Vector3::z()) * setpoint.yaw_rate_ff_radps;
        for i in 0..3 {
            rate_sp[i] = rate_sp[i].clamp(-self.rate_limit_radps[i], self.rate_limit_radps[i]);
        }
        rate_sp
    }
}

/// The representative with a non-negative real part (PX4's `canonical()`).
fn canonical(q: Quaternion<f64>) -> Quaternion<f64> {
    if q.w < 0.0 { -q } else { q }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_thrust_with_heading_gives_pure_yaw() {
        let sp = attitude_setpoint(Vector3::new(0.0, 0.0, 0.5), 0.7, 0.0);
        let (r, p, y) = sp.attitude.euler_angles();
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12 && (y - 0.7).abs() < 1e-12);
        assert!((sp.thrust - 0.5).abs() < 1e-12);
    }

    #[test]
    fn forward_thrust_pitches_nose_down() {
        // Accelerating towards +X tilts body Z towards +X: a positive pitch about +Y (FLU).
        let sp = attitude_setpoint(Vector3::new(0.1, 0.0, 0.5), 0.0, 0.0);
        let (_, p, _) = sp.attitude.euler_angles();
        assert!(p > 0.0);
    }

    #[test]
    fn small_yaw_error_sees_mc_yaw_p() {
        let params = Px4Params::default();
        let c = AttitudeController::new(&params);
        let sp = AttitudeSetpoint {
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.01),
            thrust: 0.5,
            yaw_rate_ff_radps: 0.0,
        };
        let rate = c.update(&UnitQuaternion::identity(), &sp);
        assert!(
            (rate.z / 0.01 - params.mc_yaw_p).abs() < 0.01,
            "{}",
            rate.z / 0.01
        );
    }
}
