//! The robot kinds, each behind one trait.
//!
//! A kind lives in its own folder ([`rover`], [`quadrotor`], [`arm`]) and implements
//! [`Robot`] once on its compiled model: how it is spawned into the world, when its camera
//! shoots, and what it does in each stage of the tick (sense, perceive, plan, control,
//! actuate, evaluate), plus what it reports, traces and records. Per kind there are three
//! types:
//!
//! - the **model** (immutable, compiled from the scenario; the type that implements
//!   [`Robot`]), held in [`RobotModel`];
//! - the **state** (everything that changes; snapshotted with the run), held in
//!   [`RobotState`];
//! - the **scratch** (buffers that are a pure function of the state, such as camera
//!   frames and planner workspaces; rebuilt, never snapshotted), held in [`RobotScratch`]
//!   inside the sensor rig.
//!
//! The three enums below are closed, and [`each_kind!`](crate::each_kind) is the only
//! `match` on the kind: the engine calls a stage on every robot through it, in the
//! model's robot order. Adding a kind is one folder plus one line per enum and one arm in
//! that macro (docs/architecture.md, "Adding a robot kind").
//!
//! The model's robots are ordered by kind (rovers, then quadrotors, then arms), each kind
//! in file order; a robot's index in that order is its tag in the world.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::Isometry3;
use roboloop_sim::{RoadWorld, SemanticClass, SimWorld};
use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::scenario::{ControllerSpec, PerceptionSpec, RobotKind, RobotSpec, Scenario};

pub mod arm;
pub mod camera;
mod external;
pub mod quadrotor;
pub mod rover;
pub mod segmentation;

pub use camera::{CameraModel, CameraOutput, Perception, Shooter};
pub use external::{Command, Observation, no_command};

/// Where a robot stands with its task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TaskStatus {
    /// Still trying.
    Running,
    /// Completed the task at this time, seconds.
    Succeeded(f64),
    /// Failed, with the reason.
    Failed(String),
}

/// How a run or one robot's task ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Every robot completed its task.
    Success,
    /// A task failed (a result, not an error).
    Failure,
    /// The simulation could not go on (divergence, bad numbers).
    Error,
}

/// One robot's part of `report.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotReport {
    /// Its task's outcome.
    pub outcome: Outcome,
    /// Why.
    pub reason: String,
    /// Its metrics, by name.
    pub metrics: BTreeMap<String, f64>,
}

/// What the engine knows at a stage: the step, the physics period and the world's road.
#[derive(Clone, Copy)]
pub struct StepContext<'a> {
    /// The step the tick runs at (before the physics step), or after it in `evaluate`.
    pub n: u64,
    /// Physics step, seconds.
    pub dt_secs: f64,
    /// The road, when the world has one.
    pub road: Option<&'a RoadWorld>,
}

impl StepContext<'_> {
    /// Simulated time at step `n`, seconds.
    pub fn t_secs(&self) -> f64 {
        self.n as f64 * self.dt_secs
    }
}

/// A robot kind. Implemented once per kind, on its compiled model.
///
/// Every stage method has a default that does nothing, so a kind writes only the stages
/// it takes part in. Stages run in the order the engine's tick gives (`engine::tick`).
pub trait Robot {
    /// What changes during a run (snapshotted).
    type State;
    /// Rebuilt buffers: the camera output and anything derived from the state.
    type Scratch: KindScratch;

    /// The robot's unique name.
    fn name(&self) -> &str;

    /// Its camera, if it has one.
    fn camera(&self) -> Option<&CameraModel>;

    /// Where its camera's masks come from.
    fn perception(&self) -> &Perception;

    /// Spawns the robot into `world` (its index in the model is `index`) and returns its
    /// state at t = 0. `seed` is the run's seed for the robot's own random streams.
    fn spawn(&self, world: &mut SimWorld, index: usize, seed: u64) -> Result<Self::State, Error>;

    /// The rig-side buffers for `state`, or `None` when the robot takes no frames.
    fn scratch(&self, state: &Self::State) -> Result<Option<Self::Scratch>, Error>;

    /// The class ids its camera's mask calls positive (floor, road, workpiece).
    fn positive_classes(&self) -> &[u8];

    /// Whether its camera shoots when the task asks (the arm's scan) rather than at the
    /// camera's rate.
    fn camera_on_demand(&self) -> bool {
        false
    }

    /// Whether the camera shoots at step `n` (read before any robot captures).
    fn wants_frame(&self, _state: &Self::State, _n: u64) -> bool {
        false
    }

    /// Takes the frame [`Robot::wants_frame`] asked for.
    fn capture(
        &self,
        _state: &mut Self::State,
        _scratch: &mut Self::Scratch,
        _shooter: &mut Shooter<'_>,
        _world: &SimWorld,
        _n: u64,
    ) -> Result<(), Error> {
        Ok(())
    }

    /// Whether the robot's `External` controller waits for a command at step `n` (its
    /// control instants while its task runs).
    fn wants_command(&self, _state: &Self::State, _n: u64) -> bool {
        false
    }

    /// Hands a command to the robot's `External` controller; it is used at the next
    /// control instant. `Err` when the robot takes no commands or not this kind.
    fn set_command(&self, _state: &mut Self::State, _command: &Command) -> Result<(), String> {
        Err(format!(
            "robot '{}': its controller is not External, so it takes no commands",
            self.name()
        ))
    }

    /// Reads the robot's sensors other than the camera (encoders, ground truth).
    fn sense(&self, _state: &mut Self::State, _world: &SimWorld) {}

    /// Turns the latest frame into masks, maps and estimates.
    fn perceive(
        &self,
        _state: &mut Self::State,
        _scratch: &mut Self::Scratch,
        _ctx: &StepContext<'_>,
    ) -> Result<(), Error> {
        Ok(())
    }

    /// Global planning.
    fn plan(
        &self,
        _state: &mut Self::State,
        _scratch: Option<&mut Self::Scratch>,
        _ctx: &StepContext<'_>,
    ) {
    }

    /// Measurements to commands. An `Err` ends the run with an error (a non-finite
    /// command, for instance); the message names the robot and the time.
    fn control(
        &self,
        _state: &mut Self::State,
        _scratch: Option<&mut Self::Scratch>,
        _world: &SimWorld,
        _ctx: &StepContext<'_>,
    ) -> Result<(), String> {
        Ok(())
    }

    /// Commands to actuators, every physics step.
    fn actuate(&self, _state: &mut Self::State, _world: &mut SimWorld, _ctx: &StepContext<'_>) {}

    /// Measurements right after the physics step, before the divergence check.
    fn measure(&self, _state: &mut Self::State, _world: &SimWorld, _ctx: &StepContext<'_>) {}

    /// Metrics and task conditions after the physics step (`ctx.n` is the new step).
    fn evaluate(&self, _state: &mut Self::State, _world: &SimWorld, _ctx: &StepContext<'_>) {}

    /// Where the robot stands with its task.
    fn status<'s>(&self, state: &'s Self::State) -> &'s TaskStatus;

    /// Its part of the report.
    fn report(&self, state: &Self::State, world: &SimWorld) -> RobotReport;

    /// Wall-time measurements of its own (never part of the metrics), by name.
    fn wall_timings(&self, _state: &Self::State) -> Vec<(String, f64)> {
        Vec::new()
    }

    /// Its `trace.csv` columns, without the `name.` prefix.
    fn trace_columns(&self) -> &'static [&'static str];

    /// Its `trace.csv` values for the columns, in order.
    fn trace_values(&self, state: &Self::State, world: &SimWorld, out: &mut Vec<f64>);

    /// The pose of its body in the world (the recording's transform).
    fn body_pose(&self, state: &Self::State, world: &SimWorld) -> Option<Isometry3<f64>>;

    /// The planned path, when the robot plans one (recorded).
    fn planned_path<'s>(&self, _state: &'s Self::State) -> Option<&'s [[f64; 2]]> {
        None
    }

    /// Whether the robot plans a path at all (declares the recording's path channel).
    fn plans_path(&self) -> bool {
        false
    }

    /// The last command, for the recording.
    fn command_json(&self, state: &Self::State) -> serde_json::Value;

    /// Running metrics, for the recording.
    fn metrics_json(&self, state: &Self::State) -> serde_json::Value;

    /// Its pose, velocity and joint readings now.
    fn observation(&self, state: &Self::State, world: &SimWorld) -> Observation;

    /// The step at which its task ends by running out of time (at most the run's end).
    fn time_limit_steps(&self) -> u64;
}

/// What the engine and the tools read from any kind's scratch.
pub trait KindScratch {
    /// The camera's latest frame and masks, if the robot has a camera.
    fn camera_output(&self) -> Option<&CameraOutput>;

    /// The same, to hand it a mask from outside (`perception: External`).
    fn camera_output_mut(&mut self) -> Option<&mut CameraOutput>;
}

/// A compiled robot of any kind.
#[derive(Clone, Debug)]
pub enum RobotModel {
    /// The three-wheeled differential robot.
    Rover(Box<rover::RoverModel>),
    /// The PX4-like quadrotor.
    Quadrotor(Box<quadrotor::QuadrotorModel>),
    /// The 7-DOF arm with its workpiece.
    Arm(Box<arm::ArmModel>),
}

/// The state of a robot of any kind.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum RobotState {
    /// See [`RobotModel::Rover`].
    Rover(Box<rover::RoverState>),
    /// See [`RobotModel::Quadrotor`].
    Quadrotor(Box<quadrotor::QuadState>),
    /// See [`RobotModel::Arm`].
    Arm(Box<arm::ArmState>),
}

/// The scratch of a robot of any kind.
pub enum RobotScratch {
    /// See [`RobotModel::Rover`].
    Rover(Box<rover::RoverScratch>),
    /// See [`RobotModel::Quadrotor`].
    Quadrotor(Box<quadrotor::QuadScratch>),
    /// See [`RobotModel::Arm`].
    Arm(Box<arm::ArmScratch>),
}

/// The one `match` on the robot kind. Forms:
///
/// - `each_kind!(model m, |k| body)`: `k` is the kind's model, for a `&RobotModel`;
/// - `each_kind!(scratch x, |k| body)`: `k` is the kind's scratch, for a `&RobotScratch`;
/// - `each_kind!(model, state, |m, s| body, else other)`: the model and its state (`&` or
///   `&mut RobotState`); `other` when the state is of another kind (a snapshot of
///   another scenario);
/// - `each_kind!(model, state, scratch, |m, s, x| body, else other)`: the same with the
///   scratch, for an `Option<&mut RobotScratch>` (`x` is an `Option<&mut KindScratch>`).
#[macro_export]
macro_rules! each_kind {
    (model $model:expr, |$m:ident| $body:expr) => {{
        use $crate::robots::RobotModel as M;
        match $model {
            M::Rover($m) => $body,
            M::Quadrotor($m) => $body,
            M::Arm($m) => $body,
        }
    }};
    (scratch $scratch:expr, |$x:ident| $body:expr) => {{
        use $crate::robots::RobotScratch as X;
        match $scratch {
            X::Rover($x) => $body,
            X::Quadrotor($x) => $body,
            X::Arm($x) => $body,
        }
    }};
    ($model:expr, $state:expr, |$m:ident, $s:ident| $body:expr, else $other:expr) => {{
        use $crate::robots::{RobotModel as M, RobotState as S};
        match ($model, $state) {
            (M::Rover($m), S::Rover($s)) => $body,
            (M::Quadrotor($m), S::Quadrotor($s)) => $body,
            (M::Arm($m), S::Arm($s)) => $body,
            _ => $other,
        }
    }};
    ($model:expr, $state:expr, $scratch:expr, |$m:ident, $s:ident, $x:ident| $body:expr,
     else $other:expr) => {{
        use $crate::robots::{RobotModel as M, RobotScratch as X, RobotState as S};
        match ($model, $state, $scratch) {
            (M::Rover($m), S::Rover($s), $x @ (Some(X::Rover(_)) | None)) => {
                let $x = $x.and_then(|x| match x {
                    X::Rover(x) => Some(&mut **x),
                    _ => None,
                });
                $body
            }
            (M::Quadrotor($m), S::Quadrotor($s), $x @ (Some(X::Quadrotor(_)) | None)) => {
                let $x = $x.and_then(|x| match x {
                    X::Quadrotor(x) => Some(&mut **x),
                    _ => None,
                });
                $body
            }
            (M::Arm($m), S::Arm($s), $x @ (Some(X::Arm(_)) | None)) => {
                let $x = $x.and_then(|x| match x {
                    X::Arm(x) => Some(&mut **x),
                    _ => None,
                });
                $body
            }
            _ => $other,
        }
    }};
}

/// The state of another kind than its model's: the run state was restored from a
/// snapshot of another scenario.
pub fn mismatch(name: &str) -> Error {
    Error::Snapshot(format!(
        "robot '{name}': the state is of another kind than the model (a snapshot of another scenario?)"
    ))
}

macro_rules! kind_conversions {
    ($($variant:ident: $model:ty, $state:ty, $scratch:ty;)*) => {$(
        impl From<$state> for RobotState {
            fn from(s: $state) -> Self {
                RobotState::$variant(Box::new(s))
            }
        }
        impl From<$scratch> for RobotScratch {
            fn from(x: $scratch) -> Self {
                RobotScratch::$variant(Box::new(x))
            }
        }
        impl From<$model> for RobotModel {
            fn from(m: $model) -> Self {
                RobotModel::$variant(Box::new(m))
            }
        }
    )*};
}

kind_conversions! {
    Rover: rover::RoverModel, rover::RoverState, rover::RoverScratch;
    Quadrotor: quadrotor::QuadrotorModel, quadrotor::QuadState, quadrotor::QuadScratch;
    Arm: arm::ArmModel, arm::ArmState, arm::ArmScratch;
}

impl RobotModel {
    /// Compiles the robot `r` of `scenario` (`road`: the world's road, built; `base`: the
    /// folder that relative paths of the scenario start from).
    pub fn compile(
        scenario: &Scenario,
        r: &RobotSpec,
        road: Option<&RoadWorld>,
        base: &Path,
    ) -> Result<Self, Error> {
        let perception = match &r.perception {
            PerceptionSpec::GroundTruth => Perception::GroundTruth,
            PerceptionSpec::Model {
                path,
                threshold_logit,
            } => {
                let model = segmentation::load_shared(&base.join(path))
                    .map_err(|e| e.at("perception.path"))?;
                if *threshold_logit != 0.0 && model.folded().is_none() {
                    return Err(Error::Unsupported(format!(
                        "a threshold_logit needs a Binary-SegNet or real-SegNet model, not {}",
                        path
                    ))
                    .at("perception.threshold_logit"));
                }
                Perception::Model(model, *threshold_logit)
            }
            PerceptionSpec::External => Perception::External,
        };
        let default_class = match r.kind {
            RobotKind::DiffDrive(_) => SemanticClass::Floor,
            RobotKind::Quadrotor(_) => SemanticClass::Road,
            RobotKind::Arm(_) => SemanticClass::Workpiece,
        };
        let positive_classes: Vec<u8> = r
            .positive_classes
            .clone()
            .unwrap_or_else(|| vec![default_class])
            .into_iter()
            .map(SemanticClass::id)
            .collect();
        let camera = camera::compile(scenario, r);
        Ok(match &r.kind {
            RobotKind::DiffDrive(params) => {
                rover::compile(scenario, r, params, camera, perception, positive_classes)?.into()
            }
            RobotKind::Quadrotor(params) => quadrotor::compile(
                scenario,
                r,
                params,
                road,
                camera,
                perception,
                positive_classes,
            )?
            .into(),
            RobotKind::Arm(spec) => {
                let external = match &r.controller {
                    ControllerSpec::PegInHole => None,
                    ControllerSpec::External(e) => {
                        Some(period_steps(scenario.physics.dt_secs, e.rate_hz))
                    }
                    _ => {
                        return Err(Error::Unsupported(format!(
                            "robot '{}': the arm runs the PegInHole or External controller",
                            r.name
                        )));
                    }
                };
                let mut arm = arm::compile(
                    &r.name,
                    spec,
                    &scenario.physics,
                    scenario.duration_secs,
                    camera,
                    perception,
                    positive_classes,
                )?;
                arm.external_period = external;
                arm.into()
            }
        })
    }

    /// Whether the robot waits for a command at step `n` ([`Robot::wants_command`]).
    pub fn wants_command(&self, state: &RobotState, n: u64) -> bool {
        each_kind!(self, state, |m, s| m.wants_command(s, n), else false)
    }

    /// Hands a command to the robot ([`Robot::set_command`]); a non-finite one is refused.
    pub fn set_command(&self, state: &mut RobotState, command: &Command) -> Result<(), String> {
        command.check_finite()?;
        each_kind!(self, state, |m, s| m.set_command(s, command),
            else Err(mismatch(self.name()).to_string()))
    }

    /// Its observation now ([`Robot::observation`]).
    pub fn observation(&self, state: &RobotState, world: &SimWorld) -> Observation {
        each_kind!(self, state, |m, s| m.observation(s, world), else Observation::default())
    }

    /// Its time limit in steps ([`Robot::time_limit_steps`]).
    pub fn time_limit_steps(&self) -> u64 {
        each_kind!(model self, |m| m.time_limit_steps())
    }

    /// Whether the robot's masks come from the caller (`perception: External`).
    pub fn external_perception(&self) -> bool {
        let p = each_kind!(model self, |m| m.perception());
        matches!(p, Perception::External)
    }

    /// The robot's unique name.
    pub fn name(&self) -> &str {
        each_kind!(model self, |m| m.name())
    }

    /// Its camera, if any.
    pub fn camera(&self) -> Option<&CameraModel> {
        each_kind!(model self, |m| m.camera())
    }

    /// Spawns the robot (its index in the model is `index`) and returns its state at t = 0.
    pub fn spawn(
        &self,
        world: &mut SimWorld,
        index: usize,
        seed: u64,
    ) -> Result<RobotState, Error> {
        each_kind!(model self, |m| m.spawn(world, index, seed).map(RobotState::from))
    }

    /// The rig-side buffers for `state`.
    pub fn scratch(&self, state: &RobotState) -> Result<Option<RobotScratch>, Error> {
        each_kind!(self, state, |m, s| Ok(m.scratch(s)?.map(RobotScratch::from)),
            else Err(mismatch(self.name())))
    }

    /// The rover's model, when this robot is one.
    pub fn as_rover(&self) -> Option<&rover::RoverModel> {
        if let RobotModel::Rover(m) = self {
            Some(m)
        } else {
            None
        }
    }

    /// The quadrotor's model, when this robot is one.
    pub fn as_quadrotor(&self) -> Option<&quadrotor::QuadrotorModel> {
        if let RobotModel::Quadrotor(m) = self {
            Some(m)
        } else {
            None
        }
    }

    /// The arm's model, when this robot is one.
    pub fn as_arm(&self) -> Option<&arm::ArmModel> {
        if let RobotModel::Arm(m) = self {
            Some(m)
        } else {
            None
        }
    }
}

impl RobotState {
    /// The rover's state, when this robot is one.
    pub fn as_rover(&self) -> Option<&rover::RoverState> {
        if let RobotState::Rover(s) = self {
            Some(s)
        } else {
            None
        }
    }

    /// The quadrotor's state, when this robot is one.
    pub fn as_quadrotor(&self) -> Option<&quadrotor::QuadState> {
        if let RobotState::Quadrotor(s) = self {
            Some(s)
        } else {
            None
        }
    }

    /// The arm's state, when this robot is one.
    pub fn as_arm(&self) -> Option<&arm::ArmState> {
        if let RobotState::Arm(s) = self {
            Some(s)
        } else {
            None
        }
    }
}

impl RobotScratch {
    /// The camera output inside, if the robot has one.
    pub fn camera_output(&self) -> Option<&CameraOutput> {
        each_kind!(scratch self, |x| x.camera_output())
    }

    /// The camera output inside, mutable.
    pub fn camera_output_mut(&mut self) -> Option<&mut CameraOutput> {
        each_kind!(scratch self, |x| x.camera_output_mut())
    }
}

/// The report of a robot whose task ends with `done` ("every hole filled"), from its
/// status and metrics.
pub fn task_report(status: &TaskStatus, done: &str, metrics: BTreeMap<String, f64>) -> RobotReport {
    let (outcome, reason) = match status {
        TaskStatus::Succeeded(t) => (Outcome::Success, format!("{done} by t={t:.3} s")),
        TaskStatus::Failed(why) => (Outcome::Failure, why.clone()),
        TaskStatus::Running => (
            Outcome::Failure,
            "still at its task when the run ended".into(),
        ),
    };
    RobotReport {
        outcome,
        reason,
        metrics,
    }
}

/// The number of physics steps per period of a stage running at `rate_hz` (validated to
/// divide the physics rate).
pub fn period_steps(dt_secs: f64, rate_hz: f64) -> u64 {
    ((1.0 / dt_secs) / rate_hz).round().max(1.0) as u64
}
