//! Differential-drive kinematics, wheel-speed ramping and encoder odometry.
//!
//! Inputs: a [`VelocityCommand`] (body frame) or [`WheelEncoders`] readings.
//! Outputs: a [`WheelCommand`] within the motors' limits, or an odometry [`Pose2`].
//!
//! Ramping matters: instant wheel-speed reversals make the wheels slip (measured on rapier
//! 0.36: about 10 degrees of heading lost per 90 degree turn), so commands are rate-limited
//! to the motors' angular acceleration.

use serde::{Deserialize, Serialize};

use crate::messages::{Pose2, VelocityCommand, WheelCommand, WheelEncoders, wrap_angle};

/// The geometry that maps body velocities to wheel speeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiffDriveGeometry {
    /// Wheel radius, metres (typically 0.03-0.1).
    pub wheel_radius_m: f64,
    /// Distance between the two wheel contact points, metres (typically 0.2-0.5).
    pub track_width_m: f64,
    /// Largest wheel speed the motors reach, rad/s.
    pub max_wheel_speed_radps: f64,
}

impl DiffDriveGeometry {
    /// Wheel speeds for a body velocity, scaled down together (keeping the curvature) when
    /// one wheel would exceed `max_wheel_speed_radps`.
    pub fn wheel_command(&self, cmd: VelocityCommand) -> WheelCommand {
        let half = 0.5 * self.track_width_m;
        let left = (cmd.linear_mps - cmd.angular_radps * half) / self.wheel_radius_m;
        let right = (cmd.linear_mps + cmd.angular_radps * half) / self.wheel_radius_m;
        let peak = left.abs().max(right.abs());
        let scale = if peak > self.max_wheel_speed_radps {
            self.max_wheel_speed_radps / peak
        } else {
            1.0
        };
        WheelCommand {
            left_radps: left * scale,
            right_radps: right * scale,
        }
    }

    /// Body velocity produced by the given wheel speeds (no slip).
    pub fn body_velocity(&self, wheels: WheelCommand) -> VelocityCommand {
        let r = self.wheel_radius_m;
        VelocityCommand {
            linear_mps: 0.5 * r * (wheels.left_radps + wheels.right_radps),
            angular_radps: r * (wheels.right_radps - wheels.left_radps) / self.track_width_m,
        }
    }
}

/// Rate limiter on wheel-speed commands: the output moves towards the target by at most
/// `max_accel_radps2 * dt` per update.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WheelRamp {
    /// The command currently sent to the motors.
    pub current: WheelCommand,
}

impl WheelRamp {
    /// Moves the current command towards `target` and returns it.
    pub fn update(
        &mut self,
        target: WheelCommand,
        max_accel_radps2: f64,
        dt_secs: f64,
    ) -> WheelCommand {
        let step = max_accel_radps2 * dt_secs;
        let approach = |from: f64, to: f64| from + (to - from).clamp(-step, step);
        self.current = WheelCommand {
            left_radps: approach(self.current.left_radps, target.left_radps),
            right_radps: approach(self.current.right_radps, target.right_radps),
        };
        self.current
    }
}

/// Dead-reckoning from wheel encoders (midpoint integration of the unicycle model).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// The estimated pose.
    pub pose: Pose2,
    /// The encoder reading of the previous update.
    pub last: Option<WheelEncoders>,
    /// Distance travelled by the wheel centre point, metres.
    pub distance_m: f64,
}

impl Odometry {
    /// Odometry starting at a known pose.
    pub fn new(start: Pose2) -> Self {
        Self {
            pose: start,
            last: None,
            distance_m: 0.0,
        }
    }

    /// Integrates one encoder reading and returns the new pose estimate.
    pub fn update(&mut self, geometry: &DiffDriveGeometry, reading: WheelEncoders) -> Pose2 {
        let r = geometry.wheel_radius_m;
        self.update_with(reading, [r, r], geometry.track_width_m)
    }

    /// Integrates one encoder reading with the wheel radii (left, right) and the track
    /// width the odometry believes, which a real robot knows only to its calibration.
    pub fn update_with(
        &mut self,
        reading: WheelEncoders,
        wheel_radii_m: [f64; 2],
        track_width_m: f64,
    ) -> Pose2 {
        if let Some(last) = self.last {
            let dl = wheel_radii_m[0] * (reading.left_rad - last.left_rad);
            let dr = wheel_radii_m[1] * (reading.right_rad - last.right_rad);
            let ds = 0.5 * (dl + dr);
            let dyaw = (dr - dl) / track_width_m;
            let mid = self.pose.yaw + 0.5 * dyaw;
            self.pose.x += ds * mid.cos();
            self.pose.y += ds * mid.sin();
            self.pose.yaw = wrap_angle(self.pose.yaw + dyaw);
            self.distance_m += ds.abs();
        }
        self.last = Some(reading);
        self.pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> DiffDriveGeometry {
        DiffDriveGeometry {
            wheel_radius_m: 0.05,
            track_width_m: 0.3,
            max_wheel_speed_radps: 20.0,
        }
    }

    #[test]
    fn wheel_command_round_trips_through_body_velocity() {
        let g = geometry();
        let cmd = VelocityCommand {
            linear_mps: 0.4,
            angular_radps: 0.7,
        };
        let back = g.body_velocity(g.wheel_command(cmd));
        assert!((back.linear_mps - 0.4).abs() < 1e-12);
        assert!((back.angular_radps - 0.7).abs() < 1e-12);
    }

    #[test]
    fn saturation_keeps_curvature() {
        let g = geometry();
        let cmd = VelocityCommand {
            linear_mps: 5.0,
            angular_radps: 2.0,
        };
        let w = g.wheel_command(cmd);
        assert!(w.left_radps.abs().max(w.right_radps.abs()) <= 20.0 + 1e-12);
        let back = g.body_velocity(w);
        assert!((back.angular_radps / back.linear_mps - 0.4).abs() < 1e-12);
    }

    #[test]
    fn ramp_limits_the_change_per_update() {
        let mut ramp = WheelRamp::default();
        let target = WheelCommand {
            left_radps: 10.0,
            right_radps: -10.0,
        };
        let out = ramp.update(target, 20.0, 0.1);
        assert!((out.left_radps - 2.0).abs() < 1e-12);
        assert!((out.right_radps + 2.0).abs() < 1e-12);
        for _ in 0..10 {
            ramp.update(target, 20.0, 0.1);
        }
        assert_eq!(ramp.current, target);
    }

    #[test]
    fn odometry_integrates_a_circle() {
        let g = geometry();
        let mut odo = Odometry::new(Pose2::default());
        // Right wheel faster: a left turn; a full circle brings the robot home.
        let wheels = g.wheel_command(VelocityCommand {
            linear_mps: 0.3,
            angular_radps: 0.6,
        });
        let period = std::f64::consts::TAU / 0.6;
        let steps = 10_000;
        let dt = period / steps as f64;
        for i in 0..=steps {
            let t = i as f64 * dt;
            odo.update(
                &g,
                WheelEncoders {
                    left_rad: wheels.left_radps * t,
                    right_rad: wheels.right_radps * t,
                },
            );
        }
        assert!(
            odo.pose.x.abs() < 1e-6 && odo.pose.y.abs() < 1e-6,
            "{:?}",
            odo.pose
        );
        assert!((odo.distance_m - 0.3 * period).abs() < 1e-6);
    }
}
