//! The road-following guidance of edrsnet-uav-road-following.txt, Section III-E.
//!
//! Input: RENA's target point (in the image of a downward camera, or already on the
//! ground) and the vehicle's planar pose. Output: a world-frame horizontal velocity and a
//! yaw-rate setpoint, every `dt_secs` (the paper's MAVROS interval, 25 ms), for the offboard
//! interface ([`GuidanceCommand::to_setpoint`]).
//!
//! - Position (Eq. 3-4): `v_x = Kp e_x + Ki sum(e_x dt) + Kd de_x/dt`, same for y, with
//!   `e = target - current`. The integral is a sum over a sliding window of the last
//!   `window_len` samples (the paper's guard against wind-up).
//! - Heading (Eq. 5): `u_theta` = PID on `e_theta = atan2(e_y, e_x) - theta`, wrapped.
//! - The speed is limited to `max_speed_mps` and the yaw rate to `max_yaw_rate_radps`
//!   (the paper reports 2.47 m/s mean speed; limits are ours, not the paper's).
//!
//! It does not find the target point: that is RENA's job, in `perception`.

use std::collections::VecDeque;

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::setpoint::{TrajectorySetpoint, wrap_pi};
use crate::messages::Pose2;

/// Gains and limits of the Section III-E PID guidance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenaGuidanceParams {
    /// P gain on the lateral/longitudinal error, 1/s (typically 1.0).
    pub kp_xy: f64,
    /// I gain on the windowed error integral, 1/s^2 (typically 0.05).
    pub ki_xy: f64,
    /// D gain on the error rate, dimensionless (typically 0.05).
    pub kd_xy: f64,
    /// P gain on the heading error, 1/s (typically 1.5).
    pub kp_yaw: f64,
    /// I gain on the heading error, 1/s^2 (typically 0.0).
    pub ki_yaw: f64,
    /// D gain on the heading error, dimensionless (typically 0.05).
    pub kd_yaw: f64,
    /// Samples in the sliding integral window (40 at 25 ms: one second).
    pub window_len: usize,
    /// Speed limit, m/s (2.47: the paper's mean speed).
    pub max_speed_mps: f64,
    /// Yaw-rate limit, rad/s (1.0).
    pub max_yaw_rate_radps: f64,
}

impl Default for RenaGuidanceParams {
    fn default() -> Self {
        Self {
            kp_xy: 1.0,
            ki_xy: 0.05,
            kd_xy: 0.05,
            kp_yaw: 1.5,
            ki_yaw: 0.0,
            kd_yaw: 0.05,
            window_len: 40,
            max_speed_mps: 2.47,
            max_yaw_rate_radps: 1.0,
        }
    }
}

/// One guidance output.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuidanceCommand {
    /// Horizontal velocity setpoint, world frame, m/s.
    pub velocity_mps: Vector2<f64>,
    /// Yaw-rate setpoint about world Z, rad/s.
    pub yaw_rate_radps: f64,
}

impl GuidanceCommand {
    /// An offboard setpoint: this velocity and yaw rate, holding the altitude `altitude_m`
    /// (a position whose X and Y are NaN, PX4's "not controlled").
    pub fn to_setpoint(&self, altitude_m: f64) -> TrajectorySetpoint {
        TrajectorySetpoint {
            position_m: Some(Vector3::new(f64::NAN, f64::NAN, altitude_m)),
            velocity_mps: Some(Vector3::new(self.velocity_mps.x, self.velocity_mps.y, 0.0)),
            yaw_rate_radps: Some(self.yaw_rate_radps),
            ..Default::default()
        }
    }
}

/// The guidance PID state: sliding windows and previous errors.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct RenaGuidance {
    window_xy: VecDeque<Vector2<f64>>,
    window_yaw: VecDeque<f64>,
    previous: Option<(Vector2<f64>, f64)>,
}

impl RenaGuidance {
    /// A controller with empty windows.
    pub fn new() -> Self {
        Self::default()
    }

    /// One guidance step (Eq. 3-5) towards a ground target point (world frame, m).
    pub fn update(
        &mut self,
        params: &RenaGuidanceParams,
        target_m: Vector2<f64>,
        pose: &Pose2,
        dt_secs: f64,
    ) -> GuidanceCommand {
        let e = target_m - Vector2::new(pose.x, pose.y);
        let e_theta = wrap_pi(e.y.atan2(e.x) - pose.yaw);
        push_window(&mut self.window_xy, e * dt_secs, params.window_len);
        push_window(&mut self.window_yaw, e_theta * dt_secs, params.window_len);
        let integral_xy: Vector2<f64> = self.window_xy.iter().sum();
        let integral_yaw: f64 = self.window_yaw.iter().sum();
        let (de, de_theta) = match self.previous {
            Some((pe, pt)) if dt_secs > 0.0 => {
                ((e - pe) / dt_secs, wrap_pi(e_theta - pt) / dt_secs)
            }
            _ => (Vector2::zeros(), 0.0),
        };
        self.previous = Some((e, e_theta));
        let mut v = e * params.kp_xy + integral_xy * params.ki_xy + de * params.kd_xy;
        if v.norm() > params.max_speed_mps {
            v *= params.max_speed_mps / v.norm();
        }
        let u = params.kp_yaw * e_theta + params.ki_yaw * integral_yaw + params.kd_yaw * de_theta;
        GuidanceCommand {
            velocity_mps: v,
            yaw_rate_radps: u.clamp(-params.max_yaw_rate_radps, params.max_yaw_rate_radps),
        }
    }
}

fn push_window<T>(window: &mut VecDeque<T>, value: T, len: usize) {
    window.push_back(value);
    while window.len() > len.max(1) {
        window.pop_front();
    }
}

/// Where a pixel of a nadir (straight-down) camera lands on flat ground, world frame, m.
///
/// The image's top edge points along the body's heading, `u` grows to the right and `v`
/// downwards; `hfov_rad` spans the width; `height_m` is the camera above the ground.
pub fn ground_from_nadir_pixel(
    pixel: Vector2<f64>,
    image_size: Vector2<f64>,
    hfov_rad: f64,
    height_m: f64,
    pose: &Pose2,
) -> Vector2<f64> {
    let m_per_px = 2.0 * height_m * (hfov_rad / 2.0).tan() / image_size.x.max(1.0);
    let forward = (image_size.y / 2.0 - pixel.y) * m_per_px;
    let left = (image_size.x / 2.0 - pixel.x) * m_per_px;
    let (s, c) = pose.yaw.sin_cos();
    Vector2::new(
        pose.x + c * forward - s * left,
        pose.y + s * forward + c * left,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_ahead_gives_forward_velocity_and_no_turn() {
        let p = RenaGuidanceParams::default();
        let mut g = RenaGuidance::new();
        let cmd = g.update(
            &p,
            Vector2::new(5.0, 0.0),
            &Pose2::new(0.0, 0.0, 0.0),
            0.025,
        );
        assert!((cmd.velocity_mps.x - p.max_speed_mps).abs() < 1e-9);
        assert!(cmd.yaw_rate_radps.abs() < 1e-12);
    }

    #[test]
    fn target_left_turns_left() {
        let mut g = RenaGuidance::new();
        let cmd = g.update(
            &RenaGuidanceParams::default(),
            Vector2::new(1.0, 1.0),
            &Pose2::new(0.0, 0.0, 0.0),
            0.025,
        );
        assert!(cmd.yaw_rate_radps > 0.0);
    }

    #[test]
    fn integral_window_is_bounded() {
        let p = RenaGuidanceParams {
            kp_xy: 0.0,
            kd_xy: 0.0,
            ki_xy: 1.0,
            max_speed_mps: 1e9,
            ..Default::default()
        };
        let mut g = RenaGuidance::new();
        let mut cmd = g.update(&p, Vector2::new(1.0, 0.0), &Pose2::default(), 0.025);
        for _ in 0..1000 {
            cmd = g.update(&p, Vector2::new(1.0, 0.0), &Pose2::default(), 0.025);
        }
        // 40 samples of 1 m * 25 ms.
        assert!((cmd.velocity_mps.x - 1.0).abs() < 1e-9);
    }

    #[test]
    fn image_top_centre_is_ahead() {
        let g = ground_from_nadir_pixel(
            Vector2::new(112.0, 0.0),
            Vector2::new(224.0, 224.0),
            std::f64::consts::FRAC_PI_2,
            10.0,
            &Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        assert!(g.x.abs() < 1e-9 && (g.y - 10.0).abs() < 1e-9);
    }
}
