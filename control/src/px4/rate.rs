//! PX4's body-rate PID (RateControl.cpp), run at the gyro / physics rate.
//!
//! Input: body-rate setpoint and measured gyro rate, rad/s (FLU), and `dt_secs`.
//! Output: normalised torque (roll, pitch, yaw) for the [`super::mixer`].
//! `torque = P e + I - D * lowpass(d rate / dt)`: D acts on the measured angular
//! acceleration (no derivative kick), filtered at `IMU_DGYRO_CUTOFF`. The integrator is
//! clamped to `MC_RR_INT_LIM` / `MC_PR_INT_LIM` / `MC_YR_INT_LIM`, integrates less for large
//! errors (PX4's `1 - (e / 400 deg/s)^2` factor) and not at all in a direction the mixer
//! reported saturated.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::params::{LowPass, Px4Params};

/// Which torque axes the mixer could not deliver, per sign (PX4's `control_allocator_status`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TorqueSaturation {
    /// Axis saturated towards positive torque.
    pub positive: [bool; 3],
    /// Axis saturated towards negative torque.
    pub negative: [bool; 3],
}

/// The body-rate PID and its state.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RateController {
    p: Vector3<f64>,
    i: Vector3<f64>,
    d: Vector3<f64>,
    integral_limit: Vector3<f64>,
    d_cutoff_hz: f64,
    integral: Vector3<f64>,
    previous_rate: Option<Vector3<f64>>,
    angular_accel: LowPass<Vector3<f64>>,
}

impl RateController {
    /// Gains and limits from the PX4 parameters.
    pub fn new(params: &Px4Params) -> Self {
        Self {
            p: Vector3::new(
                params.mc_rollrate_p,
                params.mc_pitchrate_p,
                params.mc_yawrate_p,
            ),
            i: Vector3::new(
                params.mc_rollrate_i,
                params.mc_pitchrate_i,
                params.mc_yawrate_i,
            ),
            d: Vector3::new(
                params.mc_rollrate_d,
                params.mc_pitchrate_d,
                params.mc_yawrate_d,
            ),
            integral_limit: Vector3::new(
                params.mc_rr_int_lim,
                params.mc_pr_int_lim,
                params.mc_yr_int_lim,
            ),
            d_cutoff_hz: params.imu_dgyro_cutoff,
            integral: Vector3::zeros(),
            previous_rate: None,
            angular_accel: LowPass::default(),
        }
    }

    /// Clears the integrator and the derivative filter (PX4 does so while landed).
    pub fn reset(&mut self) {
        self.integral = Vector3::zeros();
        self.previous_rate = None;
        self.angular_accel.reset();
    }

    /// The integrator, normalised torque.
    pub fn integral(&self) -> Vector3<f64> {
        self.integral
    }

    /// One rate-loop step: normalised torque (roll, pitch, yaw).
    pub fn update(
        &mut self,
        rate_radps: Vector3<f64>,
        rate_setpoint_radps: Vector3<f64>,
        saturation: TorqueSaturation,
        dt_secs: f64,
    ) -> Vector3<f64> {
        let raw_accel = match self.previous_rate {
            Some(prev) if dt_secs > 0.0 => (rate_radps - prev) / dt_secs,
            _ => Vector3::zeros(),
        };
        self.previous_rate = Some(rate_radps);
        let accel = self
            .angular_accel
            .update(raw_accel, self.d_cutoff_hz, dt_secs);
        let error = rate_setpoint_radps - rate_radps;
        let torque = self.p.component_mul(&error) + self.integral - self.d.component_mul(&accel);
        self.integrate(error, saturation, dt_secs);
        torque
    }

    fn integrate(&mut self, error: Vector3<f64>, saturation: TorqueSaturation, dt_secs: f64) {
        let large_error_radps = 400f64.to_radians();
        for axis in 0..3 {
            let e = error[axis];
            if (saturation.positive[axis] && e > 0.0) || (saturation.negative[axis] && e < 0.0) {
                continue;
            }
            let factor = (1.0 - (e / large_error_radps).powi(2)).max(0.0);
            let next = self.integral[axis] + factor * self.i[axis] * e * dt_secs;
            let limit = self.integral_limit[axis];
            self.integral[axis] = next.clamp(-limit, limit);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrator_is_clamped_to_its_limit() {
        let params = Px4Params::default();
        let mut c = RateController::new(&params);
        for _ in 0..100_000 {
            c.update(
                Vector3::zeros(),
                Vector3::new(1.0, -1.0, 1.0),
                TorqueSaturation::default(),
                0.0025,
            );
        }
        let i = c.integral();
        assert!((i.x - params.mc_rr_int_lim).abs() < 1e-12);
        assert!((i.y + params.mc_pr_int_lim).abs() < 1e-12);
        assert!((i.z - params.mc_yr_int_lim).abs() < 1e-12);
    }

    #[test]
    fn saturated_direction_does_not_integrate() {
        let mut c = RateController::new(&Px4Params::default());
        let sat = TorqueSaturation {
            positive: [true; 3],
            negative: [false; 3],
        };
        c.update(Vector3::zeros(), Vector3::new(1.0, 1.0, 1.0), sat, 0.01);
        assert_eq!(c.integral(), Vector3::zeros());
    }
}
