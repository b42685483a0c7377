//! One fixed-step tick of the closed loop, as a list of named stages:
//!
//! sense -> perceive -> plan -> control -> actuate -> physics -> evaluate
//!
//! Every stage runs at an integer divisor of the physics rate. A stage with period `P`
//! steps runs at the steps `n` with `n % P == 0`, starting with step 0 (t = 0), before the
//! physics step that goes from `t_n` to `t_{n+1}`. Its output is held constant until its
//! next run: a zero-order hold whose first sample is taken at t = 0, like Drake's
//! `ZeroOrderHold` with offset 0. Sensing happens before acting within a step
//! (MuJoCo's `mj_step1` / `mj_step2` split).
//!
//! Inputs: `&Model` (never changes). Outputs: the new `&mut RunState`, and an
//! [`Ending`] when the run is over. Wall time per stage goes into [`StageTimers`]; it is
//! measured, never used by the simulation.

use std::time::Instant;

use roboloop_sim::SemanticClass;

use crate::model::{Controller, Model};
use crate::navigation;
use crate::quadrotor;
use crate::rig::SensorRig;
use crate::state::{RunState, TaskStatus};

/// The stages of a tick, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Read encoders, ground truth and cameras.
    Sense,
    /// Turn camera frames into labels and maps.
    Perceive,
    /// Global and local planning.
    Plan,
    /// Controllers: measurements to commands.
    Control,
    /// Commands to actuators (ramps, motor targets).
    Actuate,
    /// The rapier step.
    Physics,
    /// Divergence checks, metrics and task conditions.
    Evaluate,
}

impl Stage {
    /// All stages in tick order.
    pub const ALL: [Stage; 7] = [
        Stage::Sense,
        Stage::Perceive,
        Stage::Plan,
        Stage::Control,
        Stage::Actuate,
        Stage::Physics,
        Stage::Evaluate,
    ];

    /// The stage's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Sense => "sense",
            Stage::Perceive => "perceive",
            Stage::Plan => "plan",
            Stage::Control => "control",
            Stage::Actuate => "actuate",
            Stage::Physics => "physics",
            Stage::Evaluate => "evaluate",
        }
    }
}

/// Accumulated wall time per stage, seconds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageTimers {
    /// Indexed like [`Stage::ALL`].
    pub secs: [f64; 7],
}

impl StageTimers {
    fn time<T>(&mut self, stage: Stage, f: impl FnOnce() -> T) -> T {
        let outer = CURRENT_STAGE.replace(Some(stage));
        let start = Instant::now();
        let out = f();
        self.secs[stage as usize] += start.elapsed().as_secs_f64();
        CURRENT_STAGE.set(outer);
        out
    }
}

thread_local! {
    /// The stage this thread is running, set around each stage by [`StageTimers`].
    static CURRENT_STAGE: std::cell::Cell<Option<Stage>> = const { std::cell::Cell::new(None) };
}

/// The stage of [`tick`] that the calling thread is in, or `None` outside a tick. For
/// diagnostics that attribute costs to stages from outside the tick (the counting
/// allocator of `tests/alloc_steady_state.rs`); it never allocates, so an allocator may
/// call it.
pub fn current_stage() -> Option<Stage> {
    CURRENT_STAGE.get()
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Every robot completed its task.
    Success,
    /// A task failed (a result, not an error).
    Failure,
    /// The simulation could not go on (divergence, bad numbers).
    Error,
}

/// The end of a run: outcome and a named reason.
#[derive(Clone, Debug, PartialEq)]
pub struct Ending {
    /// The outcome.
    pub outcome: Outcome,
    /// Why, e.g. `diverged: body 'rover/chassis' position is NaN at t=3.120 s`.
    pub reason: String,
}

/// Advances the run by one physics step; returns the ending once the run is over.
/// `rig` holds the renderer and camera outputs (`None` when no robot has a camera).
pub fn tick(
    model: &Model,
    state: &mut RunState,
    rig: Option<&mut SensorRig>,
    timers: &mut StageTimers,
) -> Option<Ending> {
    let n = state.step;
    timers.time(Stage::Sense, || sense(model, state));
    let mut rig = rig;
    if let Some(rig) = rig.as_deref_mut() {
        let t = state.time_secs(model);
        let captured = timers.time(Stage::Sense, || rig.capture(model, state, n));
        if let Err(e) = captured {
            return Some(Ending {
                outcome: Outcome::Error,
                reason: format!("sensing failed at t={t:.3} s: {e}"),
            });
        }
        if let Err(e) = timers.time(Stage::Perceive, || perceive(model, state, rig, n)) {
            return Some(Ending {
                outcome: Outcome::Error,
                reason: format!("perception failed at t={t:.3} s: {e}"),
            });
        }
        timers.time(Stage::Plan, || plan(model, state, rig, n));
    }
    if let Some(ending) = timers.time(Stage::Control, || control(model, state, rig, n)) {
        return Some(ending);
    }
    timers.time(Stage::Actuate, || actuate(model, state));
    timers.time(Stage::Physics, || {
        state.step += 1;
        let t_next = state.time_secs(model);
        state.world.drive_kinematics(t_next);
        state.world.step();
    });
    timers.time(Stage::Evaluate, || {
        measure_clearance(model, state, n);
        evaluate(model, state)
    })
}

fn sense(model: &Model, state: &mut RunState) {
    for (robot, r) in state.robots.iter_mut().zip(&model.robots) {
        robot.encoders = robot.body.read_encoders(&state.world);
        robot.odometry.update(&r.params.geometry(), robot.encoders);
        robot.ground_truth = robot.body.pose2(&state.world);
    }
}

/// Perception: the mask of the robot's positive classes, from the labels or from its
/// segmentation model (scored against the labels); robots running the navigation pipeline
/// fuse it into their map.
fn perceive(
    model: &Model,
    state: &mut RunState,
    rig: &mut SensorRig,
    n: u64,
) -> Result<(), crate::Error> {
    for (i, r) in model.robots.iter().enumerate() {
        let (Some(camera), Some(Some(out))) = (&r.camera, rig.outputs.get_mut(i)) else {
            continue;
        };
        if !n.is_multiple_of(camera.period) {
            continue;
        }
        let robot = &mut state.robots[i];
        if let Some(iou) = out.segment(&r.positive_classes)? {
            robot.metrics.mask_iou_sum += iou;
            robot.metrics.mask_frames += 1;
        }
        if let (Controller::Navigation(nav), Some(nav_state), Some(Some(scratch))) =
            (&r.controller, robot.nav.as_mut(), rig.nav.get_mut(i))
        {
            navigation::map_frame(nav, nav_state, scratch, &out.floor, robot.ground_truth)?;
        }
    }
    for ((q, st), scratch) in model
        .quadrotors
        .iter()
        .zip(&mut state.quadrotors)
        .zip(&mut rig.quads)
    {
        if !n.is_multiple_of(q.camera.period) {
            continue;
        }
        if let Some(iou) = scratch.out.segment(&q.positive_classes)? {
            st.metrics.mask_iou_sum += iou;
            st.metrics.mask_frames += 1;
        }
    }
    for ((a, st), out) in model.arms.iter().zip(&mut state.arms).zip(&mut rig.arms) {
        if let (Some(plan), Some(scan), Some(out)) = (&a.scan, st.scan.as_mut(), out.as_mut())
            && scan.frame_ready
        {
            crate::arm::scan::take_frame(
                plan,
                scan,
                out,
                &a.positive_classes,
                &st.truth,
                &mut st.camera_rng,
            )?;
        }
    }
    Ok(())
}

/// Global planning at the planner rate, and whenever the local planner asks.
fn plan(model: &Model, state: &mut RunState, rig: &mut SensorRig, n: u64) {
    for (i, r) in model.robots.iter().enumerate() {
        let robot = &mut state.robots[i];
        if let (Controller::Navigation(nav), Some(nav_state), Some(Some(scratch))) =
            (&r.controller, robot.nav.as_mut(), rig.nav.get_mut(i))
            && robot.status == TaskStatus::Running
            && (n.is_multiple_of(nav.plan_period) || nav_state.replan)
        {
            navigation::plan(
                nav,
                r.goal_m,
                r.goal_radius_m,
                nav_state,
                scratch,
                robot.ground_truth,
            );
        }
    }
    let t = state.time_secs(model);
    for (a, st) in model.arms.iter().zip(&mut state.arms) {
        crate::arm::plan(a, st, t);
    }
}

fn control(
    model: &Model,
    state: &mut RunState,
    mut rig: Option<&mut SensorRig>,
    n: u64,
) -> Option<Ending> {
    let t = state.time_secs(model);
    for (i, (robot, r)) in state.robots.iter_mut().zip(&model.robots).enumerate() {
        if !n.is_multiple_of(r.control_period) {
            continue;
        }
        let cmd = if robot.status != TaskStatus::Running {
            Default::default()
        } else {
            match &r.controller {
                Controller::GoToGoal(g) => g.command(&mut robot.controller, robot.ground_truth),
                Controller::Navigation(nav) => {
                    let scratch = rig
                        .as_deref_mut()
                        .and_then(|rig| rig.nav.get_mut(i))
                        .and_then(Option::as_mut);
                    match (robot.nav.as_mut(), scratch) {
                        (Some(nav_state), Some(scratch)) => navigation::control(
                            nav,
                            nav_state,
                            scratch,
                            robot.ground_truth,
                            robot.held_velocity,
                        ),
                        _ => Default::default(),
                    }
                }
            }
        };
        if !(cmd.linear_mps.is_finite() && cmd.angular_radps.is_finite()) {
            return Some(Ending {
                outcome: Outcome::Error,
                reason: format!(
                    "diverged: robot '{}' controller output is not finite at t={t:.3} s",
                    r.name
                ),
            });
        }
        robot.held_velocity = cmd;
        robot.held_wheels = r.params.geometry().wheel_command(cmd);
    }
    for (a, st) in model.arms.iter().zip(&mut state.arms) {
        crate::arm::control(a, st, &state.world, n, model.dt_secs);
    }
    if let Some(road) = &model.road {
        for (k, (q, st)) in model
            .quadrotors
            .iter()
            .zip(&mut state.quadrotors)
            .enumerate()
        {
            let scratch = rig.as_deref_mut().and_then(|rig| rig.quads.get_mut(k));
            quadrotor::control(q, st, scratch, &state.world, road, n, model.dt_secs);
        }
    }
    None
}

/// Ground-truth clearance of each robot (any of its colliders), sampled at its controller
/// rate.
fn measure_clearance(model: &Model, state: &mut RunState, n: u64) {
    for (i, (robot, r)) in state.robots.iter_mut().zip(&model.robots).enumerate() {
        if !n.is_multiple_of(r.control_period) {
            continue;
        }
        let chassis = robot.body.colliders[0];
        let d = state.world.min_distance(chassis, |t| {
            t.robot != Some(i) && t.class != SemanticClass::Floor
        });
        if let Some(d) = d {
            let m = &mut robot.metrics.min_clearance_m;
            *m = Some(m.map_or(d, |old| old.min(d)));
        }
    }
}

fn actuate(model: &Model, state: &mut RunState) {
    let t = state.time_secs(model);
    for st in &mut state.quadrotors {
        quadrotor::actuate(st, &mut state.world, t, model.dt_secs);
    }
    for st in &mut state.arms {
        crate::arm::actuate(st, &mut state.world);
    }
    for (robot, r) in state.robots.iter_mut().zip(&model.robots) {
        let wheels = robot.ramp.update(
            robot.held_wheels,
            r.params.max_wheel_accel_radps2,
            model.dt_secs,
        );
        robot
            .body
            .set_wheel_speeds(&mut state.world, wheels, r.params.motor_gain);
    }
}

fn evaluate(model: &Model, state: &mut RunState) -> Option<Ending> {
    let t = state.time_secs(model);
    if let Err(d) = state.world.check_finite() {
        return Some(Ending {
            outcome: Outcome::Error,
            reason: format!("diverged: {d} at t={t:.3} s"),
        });
    }
    for (i, (robot, r)) in state.robots.iter_mut().zip(&model.robots).enumerate() {
        let pose = robot.body.pose2(&state.world);
        let before = robot.ground_truth;
        robot.metrics.path_length_m += pose.distance_to(&before);
        robot.ground_truth = pose;

        let mut touching: Vec<String> = robot
            .body
            .colliders
            .iter()
            .flat_map(|c| state.world.touching(*c))
            .filter(|tag| tag.robot != Some(i) && tag.class != SemanticClass::Floor)
            .map(|tag| tag.name.clone())
            .collect();
        touching.sort();
        touching.dedup();
        for name in &touching {
            if robot.metrics.touching.binary_search(name).is_err() {
                robot.metrics.collisions += 1;
                robot
                    .metrics
                    .first_collision
                    .get_or_insert((name.clone(), t));
            }
        }
        robot.metrics.touching = touching;

        if robot.status != TaskStatus::Running {
            continue;
        }
        let [gx, gy] = r.goal_m;
        if (pose.x - gx).hypot(pose.y - gy) <= r.goal_radius_m {
            robot.status = TaskStatus::Succeeded(t);
        } else if r.fail_on_collision && robot.metrics.collisions > 0 {
            let (what, when) = robot.metrics.first_collision.clone().unwrap_or_default();
            robot.status = TaskStatus::Failed(format!("collided with '{what}' at t={when:.3} s"));
        } else if state.step >= r.time_limit_steps {
            robot.status = TaskStatus::Failed(format!(
                "did not reach the goal within {:.3} s",
                r.time_limit_steps as f64 * model.dt_secs
            ));
        }
    }
    if let Some(road) = &model.road {
        for (q, st) in model.quadrotors.iter().zip(&mut state.quadrotors) {
            quadrotor::evaluate(q, st, &state.world, road, state.step, model.dt_secs);
        }
    }
    for (a, st) in model.arms.iter().zip(&mut state.arms) {
        crate::arm::evaluate(a, st, &state.world, state.step, model.dt_secs);
    }
    let done = state.robots.iter().all(|r| r.status != TaskStatus::Running)
        && state
            .quadrotors
            .iter()
            .all(|q| q.status != TaskStatus::Running)
        && state.arms.iter().all(|a| a.status != TaskStatus::Running);
    if done || state.step >= model.total_steps {
        return Some(final_ending(model, state));
    }
    None
}

fn final_ending(model: &Model, state: &RunState) -> Ending {
    let end = model.total_steps as f64 * model.dt_secs;
    let status = |name: &str, status: &TaskStatus| match status {
        TaskStatus::Succeeded(_) => None,
        TaskStatus::Failed(why) => Some(format!("robot '{name}' {why}")),
        TaskStatus::Running => Some(format!(
            "robot '{name}' did not complete its task within the run's {end:.3} s"
        )),
    };
    let failures: Vec<String> = state
        .robots
        .iter()
        .zip(&model.robots)
        .filter_map(|(robot, r)| status(&r.name, &robot.status))
        .chain(
            state
                .quadrotors
                .iter()
                .zip(&model.quadrotors)
                .filter_map(|(st, q)| status(&q.name, &st.status)),
        )
        .chain(
            state
                .arms
                .iter()
                .zip(&model.arms)
                .filter_map(|(st, a)| status(&a.name, &st.status)),
        )
        .collect();
    let count = state.robots.len() + state.quadrotors.len() + state.arms.len();
    if failures.is_empty() {
        Ending {
            outcome: Outcome::Success,
            reason: match (count, state.quadrotors.is_empty() && state.arms.is_empty()) {
                (1, true) => "goal reached".into(),
                (1, false) => "task completed".into(),
                _ => "every robot completed its task".into(),
            },
        }
    } else {
        Ending {
            outcome: Outcome::Failure,
            reason: failures.join("; "),
        }
    }
}
