//! PX4's position and velocity control (PositionControl.cpp), in the world frame (Z up).
//!
//! Input: a [`TrajectorySetpoint`] and the measured [`VehicleState`], once per position-loop
//! period (50 Hz; `dt_secs` is passed in). Output: a normalised thrust vector in the world
//! frame, turned into an [`AttitudeSetpoint`] by [`super::attitude::attitude_setpoint`].
//!
//! Stages, as in PX4: position P -> velocity setpoint (+ feed-forward, speed limits) ->
//! velocity PID with D on the measured, low-pass filtered velocity derivative, output an
//! acceleration -> thrust via `MPC_THR_HOVER`, tilt limited to `MPC_TILTMAX_AIR`, vertical
//! thrust prioritised over horizontal. Anti-windup: vertical integration stops while the
//! thrust sits on a limit; horizontal uses PX4's tracking anti-windup (gain 2 / P).
//! It does not smooth references (PX4's trajectory generators); callers do that.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::params::{LowPass, Px4Params};
use super::setpoint::{TrajectorySetpoint, VehicleState};

/// Standard gravity, m/s^2 (PX4 CONSTANTS_ONE_G).
pub const ONE_G_MPS2: f64 = 9.80665;

/// The position/velocity controller and its state (integrator, derivative filter).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct PositionController {
    velocity_integral: Vector3<f64>,
    previous_velocity: Option<Vector3<f64>>,
    velocity_derivative: LowPass<Vector3<f64>>,
    /// Last normalised thrust vector, world frame.
    thrust: Vector3<f64>,
    /// Last velocity setpoint, m/s (for logs and tests).
    velocity_setpoint: Vector3<f64>,
}

impl PositionController {
    /// A controller at rest.
    pub fn new() -> Self {
        Self::default()
    }

    /// Clears integrators and filters (PX4 does this while landed).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The last velocity setpoint, m/s, world frame.
    pub fn velocity_setpoint(&self) -> Vector3<f64> {
        self.velocity_setpoint
    }

    /// The velocity integrator, m/s^2 (world frame).
    pub fn velocity_integral(&self) -> Vector3<f64> {
        self.velocity_integral
    }

    /// One position-loop step: returns the normalised thrust vector (world frame, Z up).
    pub fn update(
        &mut self,
        params: &Px4Params,
        setpoint: &TrajectorySetpoint,
        state: &VehicleState,
        dt_secs: f64,
    ) -> Vector3<f64> {
        let accel_meas = self.measured_acceleration(params, state.velocity_mps, dt_secs);
        let velocity_sp = velocity_setpoint(params, setpoint, state);
        let mut accel_sp = setpoint.acceleration_mps2.unwrap_or_else(Vector3::zeros);
        let mut velocity_error = Vector3::zeros();
        if let Some(v_sp) = velocity_sp {
            self.velocity_setpoint = v_sp;
            velocity_error = v_sp - state.velocity_mps;
            let p = Vector3::new(
                params.mpc_xy_vel_p_acc,
                params.mpc_xy_vel_p_acc,
                params.mpc_z_vel_p_acc,
            );
            let d = Vector3::new(
                params.mpc_xy_vel_d_acc,
                params.mpc_xy_vel_d_acc,
                params.mpc_z_vel_d_acc,
            );
            accel_sp += velocity_error.component_mul(&p) + self.velocity_integral
                - accel_meas.component_mul(&d);
        }
        let thrust = thrust_from_acceleration(params, accel_sp);
        if velocity_sp.is_some() {
            self.integrate(params, accel_sp, thrust, velocity_error, dt_secs);
        }
        self.thrust = thrust;
        thrust
    }

    /// Filtered derivative of the measured velocity, m/s^2.
    fn measured_acceleration(
        &mut self,
        params: &Px4Params,
        velocity: Vector3<f64>,
        dt_secs: f64,
    ) -> Vector3<f64> {
        let raw = match self.previous_velocity {
            Some(prev) if dt_secs > 0.0 => (velocity - prev) / dt_secs,
            _ => Vector3::zeros(),
        };
        self.previous_velocity = Some(velocity);
        self.velocity_derivative
            .update(raw, params.mpc_veld_lp, dt_secs)
    }

    /// PX4's velocity-integrator update with both anti-windup rules.
    fn integrate(
        &mut self,
        params: &Px4Params,
        accel_sp: Vector3<f64>,
        thrust: Vector3<f64>,
        mut velocity_error: Vector3<f64>,
        dt_secs: f64,
    ) {
        // Vertical: stop integrating into a thrust limit.
        if (thrust.z <= params.mpc_thr_min + 1e-9 && velocity_error.z <= 0.0)
            || (thrust.z >= params.mpc_thr_max - 1e-9 && velocity_error.z >= 0.0)
        {
            velocity_error.z = 0.0;
        }
        // Horizontal: tracking anti-windup against the acceleration actually produced.
        let accel_xy = Vector2::new(accel_sp.x, accel_sp.y);
        let produced_xy = Vector2::new(thrust.x, thrust.y) * (ONE_G_MPS2 / params.mpc_thr_hover);
        if accel_xy.norm_squared() > produced_xy.norm_squared() && params.mpc_xy_vel_p_acc > 0.0 {
            let arw_gain = 2.0 / params.mpc_xy_vel_p_acc;
            velocity_error.x -= arw_gain * (accel_xy.x - produced_xy.x);
            velocity_error.y -= arw_gain * (accel_xy.y - produced_xy.y);
        }
        let i = Vector3::new(
            params.mpc_xy_vel_i_acc,
            params.mpc_xy_vel_i_acc,
            params.mpc_z_vel_i_acc,
        );
        self.velocity_integral += velocity_error.component_mul(&i) * dt_secs;
        // PX4 bounds the vertical integrator to one g.
        self.velocity_integral.z = self.velocity_integral.z.clamp(-ONE_G_MPS2, ONE_G_MPS2);
    }
}

/// Position P plus velocity feed-forward, limited to the speed limits; `None` if neither a
/// position nor a velocity is set (acceleration-only control).
fn velocity_setpoint(
    params: &Px4Params,
    sp: &TrajectorySetpoint,
    state: &VehicleState,
) -> Option<Vector3<f64>> {
    let from_position = sp.position_m.map(|p| {
        // NaN components are not controlled (PX4's convention).
        let e = (p - state.position_m).map(|v| if v.is_finite() { v } else { 0.0 });
        Vector3::new(
            e.x * params.mpc_xy_p,
            e.y * params.mpc_xy_p,
            e.z * params.mpc_z_p,
        )
    });
    let v = match (from_position, sp.velocity_mps) {
        (None, None) => return None,
        (Some(a), Some(b)) => a + b,
        (Some(a), None) | (None, Some(a)) => a,
    };
    let xy = Vector2::new(v.x, v.y);
    let xy_norm = xy.norm();
    let scale = if xy_norm > params.mpc_xy_vel_max {
        params.mpc_xy_vel_max / xy_norm
    } else {
        1.0
    };
    Some(Vector3::new(
        v.x * scale,
        v.y * scale,
        v.z.clamp(-params.mpc_z_vel_max_dn, params.mpc_z_vel_max_up),
    ))
}

/// PX4's `_accelerationControl` plus thrust limiting: acceleration (world, m/s^2) -> normalised
/// thrust vector. The tilt is limited to `MPC_TILTMAX_AIR`; when the total would exceed
/// `MPC_THR_MAX` the horizontal part gives way first.
pub fn thrust_from_acceleration(params: &Px4Params, accel_sp: Vector3<f64>) -> Vector3<f64> {
    let hover = params.mpc_thr_hover;
    // Body Z from the horizontal acceleration against gravity (PX4's decoupled version).
    let mut body_z = Vector3::new(accel_sp.x, accel_sp.y, ONE_G_MPS2).normalize();
    body_z = limit_tilt(body_z, params.mpc_tiltmax_air.to_radians());
    let thrust_up = accel_sp.z * (hover / ONE_G_MPS2) + hover;
    let collective = (thrust_up / body_z.z).max(params.mpc_thr_min);
    let mut thrust = body_z * collective;
    // Vertical priority with the thrust ceiling.
    thrust.z = thrust.z.clamp(params.mpc_thr_min, params.mpc_thr_max);
    let xy_max = (params.mpc_thr_max.powi(2) - thrust.z.powi(2))
        .max(0.0)
        .sqrt();
    let xy_norm = thrust.xy().norm();
    if xy_norm > xy_max && xy_norm > 0.0 {
        thrust.x *= xy_max / xy_norm;
        thrust.y *= xy_max / xy_norm;
    }
    thrust
}

/// PX4's `ControlMath::limitTilt` against world up: rotates a unit vector towards +Z until
/// its angle from +Z is at most `max_tilt_rad`.
pub fn limit_tilt(body_z: Vector3<f64>, max_tilt_rad: f64) -> Vector3<f64> {
    let cos_tilt = body_z.z.clamp(-1.0, 1.0);
    if cos_tilt.acos() <= max_tilt_rad {
        return body_z;
    }
    let horizontal = Vector3::new(body_z.x, body_z.y, 0.0);
    let h = horizontal.norm();
    if h < 1e-12 {
        return Vector3::z();
    }
    horizontal / h * max_tilt_rad.sin() + Vector3::z() * max_tilt_rad.cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_acceleration_is_hover_thrust_straight_up() {
        let p = Px4Params::default();
        let t = thrust_from_acceleration(&p, Vector3::zeros());
        assert!((t - Vector3::new(0.0, 0.0, p.mpc_thr_hover)).norm() < 1e-12);
    }

    #[test]
    fn tilt_is_limited() {
        let p = Px4Params::default();
        let t = thrust_from_acceleration(&p, Vector3::new(50.0, 0.0, 0.0));
        let tilt = (t.z / t.norm()).acos().to_degrees();
        assert!(tilt <= p.mpc_tiltmax_air + 1e-9, "tilt {tilt}");
        assert!(t.norm() <= p.mpc_thr_max + 1e-12);
    }
}
