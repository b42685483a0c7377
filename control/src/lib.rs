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
//! - [`grid`]: the occupancy [`GridMap`], its exact distance transform and the inflated
//!   [`CostGrid`] (the papers' risk areas around obstacles).
//! - [`astar`]: A* on the 8-connected cost grid with a safety cost, returning a [`Path`].
//! - [`smoothing`]: the "improved A*" post-processing: line-of-sight pruning, gradient
//!   smoothing against the cost grid, fixed-spacing resampling.
//! - [`dwa`]: the (adaptive) dynamic window approach that follows a [`Path`] locally.
//! - [`steering`]: steering-angle change statistics, as the papers report them.
//!
//! The planners compose: `GridMap -> CostGrid -> AStarPlanner -> PathSmoother -> Path ->
//! DwaPlanner -> VelocityCommand`, with [`SteeringStats`] measuring the result.

pub mod arm;
pub mod astar;
pub mod diff_drive;
pub mod dwa;
pub mod go_to_goal;
pub mod grid;
pub mod messages;
pub mod px4;
pub mod smoothing;
pub mod steering;

pub use astar::{AStarParams, AStarPlanner, Path};
pub use diff_drive::{DiffDriveGeometry, Odometry, WheelRamp};
pub use dwa::{
    AdaptiveParams, DwaInput, DwaOutput, DwaParams, DwaPlanner, DwaState, DwaWeights,
    RotationParams,
};
pub use go_to_goal::{GoToGoal, GoToGoalParams, GoToGoalState};
pub use grid::{
    Cell, CostGrid, GridError, GridGeometry, GridMap, INSCRIBED_COST, InflationParams, LETHAL_COST,
    OccupancyParams,
};
pub use messages::{Pose2, VelocityCommand, WheelCommand, WheelEncoders};
pub use smoothing::{PathSmoother, SmoothingParams};
pub use steering::{SteeringMeter, SteeringStats};
