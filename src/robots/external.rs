//! What passes between a robot and a caller outside the loop (`controller: External`):
//! the commands it takes and the observation it gives.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// A command from outside the loop, for a robot whose controller is `External`, in the
/// units of the scenario. It is held until the next one (a zero-order hold).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Rover: body velocity, through the rover's wheel kinematics and ramp.
    Velocity {
        /// Forward speed, m/s.
        linear_mps: f64,
        /// Turn rate, rad/s (counter-clockwise).
        angular_radps: f64,
    },
    /// Rover: wheel speeds, through the ramp.
    Wheels {
        /// Left wheel, rad/s.
        left_radps: f64,
        /// Right wheel, rad/s.
        right_radps: f64,
    },
    /// Quadrotor: a PX4 offboard velocity setpoint (world frame) with a yaw rate.
    QuadVelocity {
        /// Velocity, m/s, world frame (z up).
        velocity_mps: [f64; 3],
        /// Yaw rate, rad/s.
        yaw_rate_radps: f64,
    },
    /// Quadrotor: a PX4 offboard position setpoint (world frame) with a heading.
    QuadPosition {
        /// Position, m, world frame.
        position_m: [f64; 3],
        /// Heading, rad (counter-clockwise from +X).
        yaw_rad: f64,
    },
    /// Arm: a flange twist in the arm's base frame, integrated into the flange target
    /// that the differential IK follows through an admittance (compliant to the wrist
    /// force).
    ArmTwist {
        /// Linear velocity, m/s.
        linear_mps: [f64; 3],
        /// Angular velocity, rad/s.
        angular_radps: [f64; 3],
    },
}

impl Command {
    /// Every number of the command.
    fn values(&self) -> Vec<f64> {
        match *self {
            Command::Velocity {
                linear_mps,
                angular_radps,
            } => vec![linear_mps, angular_radps],
            Command::Wheels {
                left_radps,
                right_radps,
            } => vec![left_radps, right_radps],
            Command::QuadVelocity {
                velocity_mps,
                yaw_rate_radps,
            } => [&velocity_mps[..], &[yaw_rate_radps]].concat(),
            Command::QuadPosition {
                position_m,
                yaw_rad,
            } => [&position_m[..], &[yaw_rad]].concat(),
            Command::ArmTwist {
                linear_mps,
                angular_radps,
            } => [linear_mps, angular_radps].concat(),
        }
    }

    /// `Err` with the reason when a number is not finite.
    pub fn check_finite(&self) -> Result<(), String> {
        match self.values().iter().position(|v| !v.is_finite()) {
            Some(i) => Err(format!("command {self:?}: value {i} is not finite")),
            None => Ok(()),
        }
    }
}

/// What a robot's own sensors and state say about it, for a controller outside the loop
/// (the Python package's observation).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The body's pose: x, y, z (m), then the quaternion qx, qy, qz, qw. The rover's
    /// chassis and the quadrotor's body in the world; the arm's flange in its base frame
    /// (the frame its twists are in).
    pub pose: [f64; 7],
    /// Linear (m/s) then angular (rad/s) velocity, in the frame of `pose`.
    pub velocity: [f64; 6],
    /// Rover: the wheel encoders (left, right), rad. Quadrotor: the four motor commands,
    /// 0..1. Arm: the seven joint positions, rad, then the seven joint velocities, rad/s.
    pub joints: Vec<f64>,
    /// Arm: the wrist's force (N) then torque (N m, about the flange origin), base frame;
    /// zeros for the others.
    pub wrench: [f64; 6],
}

impl Observation {
    /// `pose` from an isometry.
    pub fn pose_of(p: &Isometry3<f64>) -> [f64; 7] {
        let t = p.translation.vector;
        let q = p.rotation.coords;
        [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
    }
}

/// The error of a controller `External` that reached a control instant without a command.
pub fn no_command(name: &str, t_secs: f64) -> String {
    format!(
        "robot '{name}': its controller is External and no command was given for t={t_secs:.3} s \
         (External commands come through roboloop's library (session::Session) or its \
         Python package, not the command line)"
    )
}
