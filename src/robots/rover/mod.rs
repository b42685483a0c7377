//! The three-wheeled differential-drive robot: a waypoint follower on the ground-truth pose
//! ([`Controller::GoToGoal`]), or the camera navigation pipeline ([`navigation`]: floor
//! mask -> bird's-eye grid -> A* -> smoothing -> adaptive DWA).
//!
//! Per tick: encoders, odometry and the ground-truth pose (sense); the camera frame at its
//! rate; the mask and the map (perceive); A* at the planner rate or when DWA asks (plan);
//! the controller at its rate (control); the wheel-speed ramp every step (actuate); the
//! clearance, path length, collisions and goal after the physics step (evaluate).

use std::collections::BTreeMap;

use nalgebra::Isometry3;
use roboloop_control::{
    GoToGoal, GoToGoalState, Odometry, Pose2, VelocityCommand, WheelCommand, WheelEncoders,
    WheelRamp,
};
use roboloop_sim::{DiffDriveParams, DiffDriveRobot, SemanticClass, SimWorld};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::error::Error;
use crate::robots::camera::{CameraModel, CameraOutput, Perception, Shooter, mounted};
use crate::robots::{
    Command, KindScratch, Observation, Outcome, Robot, RobotReport, StepContext, TaskStatus,
    no_command, period_steps,
};
use crate::scenario::{ControllerSpec, RobotSpec, Scenario};

pub mod calibration;
pub mod encoders;
pub mod navigation;
pub mod optimal;
mod robot;
pub mod visual;

use navigation::{NavScratch, NavState};

/// The compiled description of one wheeled robot.
#[derive(Clone, Debug)]
pub struct RoverModel {
    /// Unique name.
    pub name: String,
    /// Physical parameters.
    pub params: DiffDriveParams,
    /// Start pose.
    pub start: Pose2,
    /// The controller.
    pub controller: Controller,
    /// The controller runs every this many physics steps.
    pub control_period: u64,
    /// The camera, if any, with its period in steps and its sampled noise std.
    pub camera: Option<CameraModel>,
    /// Goal centre (x, y), metres.
    pub goal_m: [f64; 2],
    /// Goal radius, metres.
    pub goal_radius_m: f64,
    /// The task fails when the goal is not reached by this step.
    pub time_limit_steps: u64,
    /// Any collision fails the task.
    pub fail_on_collision: bool,
    /// Where the camera's mask comes from.
    pub perception: Perception,
    /// Class ids the mask calls positive.
    pub positive_classes: Vec<u8>,
    /// The wheel encoders and the odometry's calibration.
    pub encoders: crate::scenario::EncoderSpec,
    /// The geometry the calibration errors apply to (nominal, or measured).
    pub odometry_geometry: calibration::EffectiveGeometry,
}

/// A compiled controller.
#[derive(Clone, Debug)]
pub enum Controller {
    /// A waypoint follower on the ground-truth pose.
    GoToGoal(GoToGoal),
    /// The camera navigation pipeline.
    Navigation(Box<NavigationModel>),
    /// The caller's commands ([`crate::robots::Command::Velocity`] or `Wheels`).
    External,
}

/// The compiled camera navigation pipeline.
#[derive(Clone, Debug)]
pub struct NavigationModel {
    /// A* reruns every this many physics steps.
    pub plan_period: u64,
    /// World grid minimum corner, metres (the ground's corner).
    pub map_origin_m: [f64; 2],
    /// World grid size, cells (the ground at `tuning.map_resolution_m`).
    pub map_cells: [usize; 2],
    /// The scenario's tuning, with `dwa.control_period_secs` set from the controller rate.
    pub tuning: crate::scenario::NavigationSpec,
    /// Per camera frame, the factor on the log-odds of obstacle cells out of view
    /// (`exp(-frame period / obstacle_memory_secs)`); `None` keeps them.
    pub unseen_retain: Option<f32>,
}

/// The mutable state of one wheeled robot.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RoverState {
    /// Handles into the world and encoder unwrapping state.
    pub body: DiffDriveRobot,
    /// The robot's index among the model's robots (its tag in the world).
    pub index: usize,
    /// The last encoder reading (sense stage): what the encoders report.
    pub encoders: WheelEncoders,
    /// The encoders' calibration and jitter stream.
    pub encoder: encoders::EncoderState,
    /// Dead reckoning from the encoders.
    pub odometry: Odometry,
    /// Ground-truth pose at the last sense stage.
    pub ground_truth: Pose2,
    /// Controller state.
    pub controller: GoToGoalState,
    /// The controller's last output, held between control ticks.
    pub held_velocity: VelocityCommand,
    /// Wheel targets from `held_velocity`, held between control ticks.
    pub held_wheels: WheelCommand,
    /// Rate limiter between the held targets and the motors.
    pub ramp: WheelRamp,
    /// Running metrics.
    pub metrics: RoverMetrics,
    /// Task status.
    pub status: TaskStatus,
    /// The camera's sensor-noise stream.
    pub camera_rng: rand_chacha::ChaCha8Rng,
    /// The navigation pipeline's state, for robots that run it.
    pub nav: Option<NavState>,
    /// The caller's command for the next control instant (controller `External`).
    pub external: Option<crate::robots::Command>,
    /// The visual odometry (`localization: VisualOdometry`).
    pub visual: Option<visual::VisualOdometryState>,
}

/// See [`RoverMetrics::collision_in_map`]: the chassis' half-length (0.15 m) and a
/// decimetre for the mask's placement of an obstacle's foot, metres.
pub const COLLISION_MAP_RADIUS_M: f64 = 0.25;

/// Running metrics of one wheeled robot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoverMetrics {
    /// Planar distance travelled by the chassis centre, metres.
    pub path_length_m: f64,
    /// Number of contact onsets with obstacles, walls or other robots.
    pub collisions: u64,
    /// Names of what the robot touches now (sorted), to count onsets only.
    pub touching: Vec<String>,
    /// The first collision: what was hit and when, seconds.
    pub first_collision: Option<(String, f64)>,
    /// Whether, at the first collision, the navigation map held an obstacle cell within
    /// [`COLLISION_MAP_RADIUS_M`] of the pose the robot navigates on: `true` when the
    /// obstacle was mapped and the planners drove into it anyway, `false` when the mask or
    /// the map missed it (`None` without a collision or a map).
    #[serde(default)]
    pub collision_in_map: Option<bool>,
    /// Camera frames taken.
    pub camera_frames: u64,
    /// Smallest distance between the robot and an obstacle, wall or other robot, sampled
    /// at the controller rate, metres (`None` until measured).
    pub min_clearance_m: Option<f64>,
    /// Sum over model-segmented frames of the mask's IoU against the labels (frames where
    /// neither has a positive pixel count as 1).
    pub mask_iou_sum: f64,
    /// Frames scored into `mask_iou_sum`.
    pub mask_frames: u64,
    /// Length of A*'s shortest collision-free path on the true map at t = 0, metres.
    pub optimal_path_length_m: Option<f64>,
}

/// The rig-side buffers of one wheeled robot with a camera.
pub struct RoverScratch {
    /// The camera's latest frame and masks.
    pub out: CameraOutput,
    /// The navigation pipeline's buffers, for robots that run it.
    pub nav: Option<NavScratch>,
}

impl KindScratch for RoverScratch {
    fn camera_output(&self) -> Option<&CameraOutput> {
        Some(&self.out)
    }

    fn camera_output_mut(&mut self) -> Option<&mut CameraOutput> {
        Some(&mut self.out)
    }
}

/// Compiles the wheeled robot `r` of `scenario`.
pub fn compile(
    scenario: &Scenario,
    r: &RobotSpec,
    params: &DiffDriveParams,
    camera: Option<CameraModel>,
    perception: Perception,
    positive_classes: Vec<u8>,
) -> Result<RoverModel, Error> {
    let dt = scenario.physics.dt_secs;
    let total_steps = (scenario.duration_secs / dt).round() as u64;
    let goal = r.task.goal.as_ref().ok_or_else(|| {
        Error::Unsupported(format!(
            "robot '{}': the wheeled robot needs task.goal",
            r.name
        ))
    })?;
    let (controller, rate_hz) = match &r.controller {
        ControllerSpec::GoToGoal {
            rate_hz,
            waypoints_m,
            tuning,
        } => (
            Controller::GoToGoal(GoToGoal {
                params: tuning.clone(),
                waypoints: waypoints_m.clone(),
                goal: goal.position_m,
                goal_tolerance_m: 0.5 * goal.radius_m,
            }),
            *rate_hz,
        ),
        ControllerSpec::Navigation(n) => {
            let g = scenario.world.ground.as_ref().ok_or_else(|| {
                Error::Unsupported(format!(
                    "robot '{}': Navigation maps world.ground, which is missing",
                    r.name
                ))
            })?;
            let cells = |size: f64| (size / n.map_resolution_m).ceil() as usize;
            let mut tuning = n.clone();
            tuning.dwa.control_period_secs = 1.0 / n.rate_hz;
            let frame_secs = r
                .sensors
                .camera
                .as_ref()
                .map_or(dt, |c| period_steps(dt, c.rate_hz) as f64 * dt);
            let unseen_retain = n
                .obstacle_memory_secs
                .map(|tau| (-frame_secs / tau).exp() as f32);
            (
                Controller::Navigation(Box::new(NavigationModel {
                    plan_period: period_steps(dt, n.planner_rate_hz),
                    map_origin_m: [-0.5 * g.size_m[0], -0.5 * g.size_m[1]],
                    map_cells: [cells(g.size_m[0]), cells(g.size_m[1])],
                    tuning,
                    unseen_retain,
                })),
                n.rate_hz,
            )
        }
        ControllerSpec::External(e) => (Controller::External, e.rate_hz),
        ControllerSpec::RoadFollowing(_) | ControllerSpec::PegInHole => {
            return Err(Error::Unsupported(format!(
                "robot '{}': the wheeled robot runs GoToGoal, Navigation or External",
                r.name
            )));
        }
    };
    let time_limit = r.task.time_limit_secs.unwrap_or(scenario.duration_secs);
    let odometry_geometry = match r.sensors.encoders.calibrated_on {
        crate::scenario::CalibrationReference::Nominal => calibration::nominal(&params.geometry()),
        crate::scenario::CalibrationReference::Measured => {
            let friction = scenario.world.ground.as_ref().map_or(1.0, |g| g.friction);
            calibration::measure(&scenario.physics, friction, params).ok_or_else(|| {
                Error::Unsupported(format!(
                    "robot '{}': sensors.encoders.calibrated_on: Measured: the robot did not \
                     drive straight and turn on the spot far enough to fit its geometry",
                    r.name
                ))
            })?
        }
    };
    Ok(RoverModel {
        name: r.name.clone(),
        params: params.clone(),
        start: Pose2::new(
            r.start.position_m[0],
            r.start.position_m[1],
            r.start.yaw_deg.to_radians(),
        ),
        controller,
        control_period: period_steps(dt, rate_hz),
        camera,
        goal_m: goal.position_m,
        goal_radius_m: goal.radius_m,
        time_limit_steps: ((time_limit / dt).round() as u64).min(total_steps),
        fail_on_collision: r.task.fail_on_collision,
        perception,
        positive_classes,
        encoders: r.sensors.encoders.clone(),
        odometry_geometry,
    })
}

impl RoverModel {
    /// The navigation pipeline's model and state with its scratch, when all three exist.
    fn navigation<'a>(
        &'a self,
        state: &'a mut RoverState,
        scratch: Option<&'a mut RoverScratch>,
    ) -> Option<(&'a NavigationModel, &'a mut NavState, &'a mut NavScratch)> {
        match (&self.controller, state.nav.as_mut(), scratch?.nav.as_mut()) {
            (Controller::Navigation(n), Some(s), Some(x)) => Some((n, s, x)),
            _ => None,
        }
    }
}

/// The wheeled robot's `trace.csv` columns.
pub const TRACE_COLUMNS: [&str; 11] = [
    "x_m",
    "y_m",
    "z_m",
    "yaw_rad",
    "cmd_linear_mps",
    "cmd_angular_radps",
    "wheel_left_radps",
    "wheel_right_radps",
    "odom_x_m",
    "odom_y_m",
    "odom_yaw_rad",
];
