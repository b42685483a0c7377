//! Everything that changes during a run, in one value (MuJoCo's `mjData`, Drake's
//! `Context`): the physics world, the step counter, each robot's sensor, controller and
//! actuator state, and its running metrics.
//!
//! A [`RunState`] can be snapshotted to bytes and restored; the continuation is
//! bit-identical (a test checks it).

use roboloop_control::{
    GoToGoalState, Odometry, Pose2, VelocityCommand, WheelCommand, WheelEncoders, WheelRamp,
};
use roboloop_sim::{DiffDriveRobot, SimWorld};
use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::model::{Controller, Model};
use crate::navigation::NavState;

/// The mutable state of a run.
#[derive(Serialize, Deserialize)]
pub struct RunState {
    /// The rapier world and its tags.
    pub world: SimWorld,
    /// Physics steps taken; simulated time is `step * dt`.
    pub step: u64,
    /// One entry per wheeled robot of the model, in order.
    pub robots: Vec<RobotState>,
    /// One entry per quadrotor of the model, in order.
    pub quadrotors: Vec<crate::quadrotor::QuadState>,
    /// One entry per arm of the model, in order.
    pub arms: Vec<crate::arm::ArmState>,
}

/// Where a robot stands with its task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TaskStatus {
    /// Still trying.
    Running,
    /// Reached the goal at this time, seconds.
    Succeeded(f64),
    /// Failed, with the reason.
    Failed(String),
}

/// The mutable state of one robot.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RobotState {
    /// Handles into the world and encoder unwrapping state.
    pub body: DiffDriveRobot,
    /// The last encoder reading (sense stage).
    pub encoders: WheelEncoders,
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
    pub metrics: RobotMetrics,
    /// Task status.
    pub status: TaskStatus,
    /// The camera's sensor-noise stream.
    pub camera_rng: rand_chacha::ChaCha8Rng,
    /// The navigation pipeline's state, for robots that run it.
    pub nav: Option<NavState>,
}

/// Running metrics of one robot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotMetrics {
    /// Planar distance travelled by the chassis centre, metres.
    pub path_length_m: f64,
    /// Number of contact onsets with obstacles, walls or other robots.
    pub collisions: u64,
    /// Names of what the robot touches now (sorted), to count onsets only.
    pub touching: Vec<String>,
    /// The first collision: what was hit and when, seconds.
    pub first_collision: Option<(String, f64)>,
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

impl RunState {
    /// The state at t = 0: the world built and every robot at rest at its start.
    pub fn initial(model: &Model) -> Result<Self, Error> {
        let mut world = SimWorld::new(&model.physics);
        if let Some((sx, sy, appearance, friction)) = model.ground {
            world.add_ground([sx, sy], appearance, friction);
        }
        for object in &model.objects {
            world.add_object(object)?;
        }
        // Before any robot is in the world: the reference path sees only the environment.
        let optimal: Vec<Option<f64>> = model
            .robots
            .iter()
            .map(|r| crate::optimal::optimal_path_length_m(&world, r))
            .collect();
        let robots = model
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| -> Result<RobotState, Error> {
                let nav = match &r.controller {
                    Controller::Navigation(n) => Some(NavState::new(n)?),
                    Controller::GoToGoal(_) => None,
                };
                let mut body = DiffDriveRobot::spawn(&mut world, &r.params, &r.name, i, r.start);
                let encoders = body.read_encoders(&world);
                let mut odometry = Odometry::new(r.start);
                odometry.update(&r.params.geometry(), encoders);
                Ok(RobotState {
                    body,
                    encoders,
                    odometry,
                    ground_truth: r.start,
                    controller: GoToGoalState::default(),
                    held_velocity: VelocityCommand::default(),
                    held_wheels: WheelCommand::default(),
                    ramp: WheelRamp::default(),
                    metrics: RobotMetrics {
                        optimal_path_length_m: optimal[i],
                        ..RobotMetrics::default()
                    },
                    status: TaskStatus::Running,
                    camera_rng: crate::rng::stream(
                        model.scenario.seed,
                        &format!("camera/{}", r.name),
                    ),
                    nav,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let quadrotors = model
            .quadrotors
            .iter()
            .map(|q| crate::quadrotor::initial_state(&mut world, q, model.scenario.seed))
            .collect::<Result<Vec<_>, _>>()?;
        let arms = model
            .arms
            .iter()
            .map(|a| crate::arm::initial_state(&mut world, a, model.scenario.seed))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            world,
            step: 0,
            robots,
            quadrotors,
            arms,
        })
    }

    /// Simulated time, seconds.
    pub fn time_secs(&self, model: &Model) -> f64 {
        self.step as f64 * model.dt_secs
    }

    /// The whole state as bytes.
    pub fn snapshot(&self) -> Result<Vec<u8>, Error> {
        bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| Error::Snapshot(e.to_string()))
    }

    /// A state from [`RunState::snapshot`] bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self, Error> {
        bincode::serde::decode_from_slice(bytes, bincode::config::standard())
            .map(|(state, _)| state)
            .map_err(|e| Error::Snapshot(e.to_string()))
    }
}
