//! Planners and controllers for roboloop's robots.
//!
//! This crate knows nalgebra and plain message types only: no physics engine, no renderer.
//! Every controller reads a measurement message and writes a command message, so a stage
//! can be swapped for another that takes and returns the same types.
//!
//! What lives here today:
//! - [`messages`]: the plain types that cross stage boundaries (`Pose2`, `VelocityCommand`,
//!   `WheelCommand`, `WheelEncoders`).
//! - [`diff_drive`]: differential-drive kinematics, wheel-speed ramping and odometry.
//! - [`go_to_goal`]: a waypoint follower on a known pose (the foundation's controller,
//!   replaced by the camera pipeline's planners where a scenario asks for them).

pub mod diff_drive;
pub mod go_to_goal;
pub mod messages;

pub use diff_drive::{DiffDriveGeometry, Odometry, WheelRamp};
pub use go_to_goal::{GoToGoal, GoToGoalParams, GoToGoalState};
pub use messages::{Pose2, VelocityCommand, WheelCommand, WheelEncoders};
