//! PX4 multicopter parameters, named and defaulted as in PX4 (issue 6's list).
//!
//! Field names are PX4's in lower case; in a scenario file they are written in PX4's own
//! upper case (`MPC_XY_P: 0.95`). Unknown names are rejected and missing ones take PX4's
//! default, so a scenario lists only what it changes.
//!
//! # What a normalised gain of 1 means
//! PX4 normalises its gains instead of using SI torques and forces:
//! - Position (`MPC_*_P`): 1 m of position error asks for 1 m/s of velocity.
//! - Velocity (`MPC_*_VEL_*_ACC`): 1 m/s of velocity error asks for 1 m/s^2 of acceleration
//!   (I: per m/s*s, D: per m/s^2). Accelerations become normalised thrust through
//!   `MPC_THR_HOVER`: an acceleration of g above hover is `MPC_THR_HOVER` more thrust.
//! - Attitude (`MC_*_P`): 1 rad of attitude error asks for 1 rad/s of body rate.
//! - Rate (`MC_*RATE_P/I/D`): 1 rad/s of rate error asks for a normalised torque of 1, which
//!   is what the mixer turns into a motor-command differential of +-1/sqrt(2) per rotor on
//!   roll and pitch and +-1 on yaw for a quad X (PX4's allocation normalisation, see
//!   [`super::mixer`]). Integrator limits (`MC_RR_INT_LIM`...) are in the same unit.
//! - Thrust: 0 is motors off, 1 is every motor at full command.
//!
//! Rates limits are in deg/s and angles in degrees, as PX4 stores them; the controllers
//! convert them to radians once.

use serde::{Deserialize, Serialize};

/// The PX4 multicopter parameter set used by [`super::FlightStack`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, rename_all = "SCREAMING_SNAKE_CASE")]
pub struct Px4Params {
    /// Horizontal position P gain, 1/s (PX4 default 0.95).
    pub mpc_xy_p: f64,
    /// Vertical position P gain, 1/s (1.0).
    pub mpc_z_p: f64,
    /// Horizontal velocity P gain, (m/s^2)/(m/s) (1.8).
    pub mpc_xy_vel_p_acc: f64,
    /// Horizontal velocity I gain, (m/s^2)/m (0.4).
    pub mpc_xy_vel_i_acc: f64,
    /// Horizontal velocity D gain, (m/s^2)/(m/s^2) (0.2), on the measured velocity.
    pub mpc_xy_vel_d_acc: f64,
    /// Vertical velocity P gain (4.0).
    pub mpc_z_vel_p_acc: f64,
    /// Vertical velocity I gain (2.0).
    pub mpc_z_vel_i_acc: f64,
    /// Vertical velocity D gain (0.0).
    pub mpc_z_vel_d_acc: f64,
    /// Cutoff of the low-pass filter on the velocity derivative, Hz (PX4 MPC_VELD_LP, 5).
    pub mpc_veld_lp: f64,
    /// Normalised thrust that holds hover (0.5).
    pub mpc_thr_hover: f64,
    /// Minimum collective normalised thrust in flight (0.12).
    pub mpc_thr_min: f64,
    /// Maximum collective normalised thrust (1.0).
    pub mpc_thr_max: f64,
    /// Maximum tilt in flight, degrees (45).
    pub mpc_tiltmax_air: f64,
    /// Maximum horizontal speed, m/s (12).
    pub mpc_xy_vel_max: f64,
    /// Maximum climb speed, m/s (3).
    pub mpc_z_vel_max_up: f64,
    /// Maximum descent speed, m/s (1.5).
    pub mpc_z_vel_max_dn: f64,
    /// Take-off climb speed, m/s (1.5).
    pub mpc_tko_speed: f64,
    /// Landing descent speed, m/s (0.7).
    pub mpc_land_speed: f64,
    /// Roll attitude P gain, 1/s (4.0; older releases 6.5).
    pub mc_roll_p: f64,
    /// Pitch attitude P gain, 1/s (4.0; older releases 6.5).
    pub mc_pitch_p: f64,
    /// Yaw attitude P gain, 1/s (2.8).
    pub mc_yaw_p: f64,
    /// Yaw weight in the attitude error, 0..1 (0.4): how much yaw may cost roll/pitch.
    pub mc_yaw_weight: f64,
    /// Roll-rate P gain (0.15).
    pub mc_rollrate_p: f64,
    /// Roll-rate I gain (0.2).
    pub mc_rollrate_i: f64,
    /// Roll-rate D gain (0.003), on the filtered measured angular acceleration.
    pub mc_rollrate_d: f64,
    /// Pitch-rate P gain (0.15).
    pub mc_pitchrate_p: f64,
    /// Pitch-rate I gain (0.2).
    pub mc_pitchrate_i: f64,
    /// Pitch-rate D gain (0.003).
    pub mc_pitchrate_d: f64,
    /// Yaw-rate P gain (0.2).
    pub mc_yawrate_p: f64,
    /// Yaw-rate I gain (0.1).
    pub mc_yawrate_i: f64,
    /// Yaw-rate D gain (0.0).
    pub mc_yawrate_d: f64,
    /// Roll-rate integrator limit, normalised torque (0.3).
    pub mc_rr_int_lim: f64,
    /// Pitch-rate integrator limit, normalised torque (0.3).
    pub mc_pr_int_lim: f64,
    /// Yaw-rate integrator limit, normalised torque (0.3).
    pub mc_yr_int_lim: f64,
    /// Maximum roll rate, deg/s (220).
    pub mc_rollrate_max: f64,
    /// Maximum pitch rate, deg/s (220).
    pub mc_pitchrate_max: f64,
    /// Maximum yaw rate, deg/s (200).
    pub mc_yawrate_max: f64,
    /// Cutoff of the low-pass filter on the rate-loop D term, Hz (PX4 IMU_DGYRO_CUTOFF, 30).
    pub imu_dgyro_cutoff: f64,
    /// Position-loop rate, Hz (50; PX4 runs it at the estimator's rate).
    pub mpc_rate_hz: f64,
    /// Offboard setpoint loss timeout, seconds. PX4 ships 1.0 s; the rule
    /// ("setpoints must stream above 2 Hz") makes it 0.5 s here.
    pub com_of_loss_t: f64,
    /// How long the failsafe holds before it lands, seconds (PX4 COM_FAIL_ACT_T, 5).
    pub com_fail_act_t: f64,
}

impl Default for Px4Params {
    fn default() -> Self {
        Self {
            mpc_xy_p: 0.95,
            mpc_z_p: 1.0,
            mpc_xy_vel_p_acc: 1.8,
            mpc_xy_vel_i_acc: 0.4,
            mpc_xy_vel_d_acc: 0.2,
            mpc_z_vel_p_acc: 4.0,
            mpc_z_vel_i_acc: 2.0,
            mpc_z_vel_d_acc: 0.0,
            mpc_veld_lp: 5.0,
            mpc_thr_hover: 0.5,
            mpc_thr_min: 0.12,
            mpc_thr_max: 1.0,
            mpc_tiltmax_air: 45.0,
            mpc_xy_vel_max: 12.0,
            mpc_z_vel_max_up: 3.0,
            mpc_z_vel_max_dn: 1.5,
            mpc_tko_speed: 1.5,
            mpc_land_speed: 0.7,
            mc_roll_p: 4.0,
            mc_pitch_p: 4.0,
            mc_yaw_p: 2.8,
            mc_yaw_weight: 0.4,
            mc_rollrate_p: 0.15,
            mc_rollrate_i: 0.2,
            mc_rollrate_d: 0.003,
            mc_pitchrate_p: 0.15,
            mc_pitchrate_i: 0.2,
            mc_pitchrate_d: 0.003,
            mc_yawrate_p: 0.2,
            mc_yawrate_i: 0.1,
            mc_yawrate_d: 0.0,
            mc_rr_int_lim: 0.3,
            mc_pr_int_lim: 0.3,
            mc_yr_int_lim: 0.3,
            mc_rollrate_max: 220.0,
            mc_pitchrate_max: 220.0,
            mc_yawrate_max: 200.0,
            imu_dgyro_cutoff: 30.0,
            mpc_rate_hz: 50.0,
            com_of_loss_t: 0.5,
            com_fail_act_t: 5.0,
        }
    }
}

/// One-pole low-pass filter `y += alpha (x - y)`, `alpha = dt / (dt + 1 / (2 pi fc))`.
///
/// A cutoff of zero or less passes the input through. The first sample initialises it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LowPass<T> {
    value: Option<T>,
}

impl<T> LowPass<T>
where
    T: Copy
        + std::ops::Add<Output = T>
        + std::ops::Sub<Output = T>
        + std::ops::Mul<f64, Output = T>,
{
    /// Feeds one sample taken `dt_secs` after the previous one; returns the filtered value.
    pub fn update(&mut self, sample: T, cutoff_hz: f64, dt_secs: f64) -> T {
        let out = match self.value {
            Some(prev) if cutoff_hz > 0.0 && dt_secs > 0.0 => {
                let rc = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
                let alpha = dt_secs / (dt_secs + rc);
                prev + (sample - prev) * alpha
            }
            _ => sample,
        };
        self.value = Some(out);
        out
    }

    /// Forgets the filter state.
    pub fn reset(&mut self) {
        self.value = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_read_with_px4_names_and_defaults() {
        let p: Px4Params = serde_json_like("{\"MPC_XY_P\": 1.2}");
        assert_eq!(p.mpc_xy_p, 1.2);
        assert_eq!(p.mc_yaw_weight, 0.4);
    }

    #[test]
    fn unknown_parameter_is_rejected() {
        let r: Result<Px4Params, _> =
            serde::de::Deserialize::deserialize(serde::de::value::MapDeserializer::<
                _,
                serde::de::value::Error,
            >::new(
                [("MPC_XY_PP", 1.0f64)].into_iter()
            ));
        assert!(r.is_err());
    }

    /// Tiny deserialiser for a flat `{"NAME": number}` map without a JSON dependency.
    fn serde_json_like(text: &str) -> Px4Params {
        let pairs: Vec<(String, f64)> = text
            .trim_matches(|c| c == '{' || c == '}')
            .split(',')
            .map(|kv| {
                let (k, v) = kv.split_once(':').expect("key: value");
                (
                    k.trim().trim_matches('"').to_string(),
                    v.trim().parse().expect("number"),
                )
            })
            .collect();
        Px4Params::deserialize(serde::de::value::MapDeserializer::<
            _,
            serde::de::value::Error,
        >::new(pairs.into_iter()))
        .expect("valid parameters")
    }
}
