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

use crate::each_kind;
use crate::engine::model::Model;
use crate::engine::rig::SensorRig;
use crate::engine::state::RunState;
pub use crate::robots::Outcome;
use crate::robots::{Robot, StepContext, TaskStatus, mismatch};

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

/// The end of a run: outcome and a named reason.
#[derive(Clone, Debug, PartialEq)]
pub struct Ending {
    /// The outcome.
    pub outcome: Outcome,
    /// Why, e.g. `diverged: body 'rover/chassis' position is NaN at t=3.120 s`.
    pub reason: String,
}

/// Advances the run by one physics step; returns the ending once the run is over.
/// `rig` holds the renderer and the robots' scratch (`None` when no robot takes frames).
///
/// Each stage runs on every robot in the model's order (rovers, quadrotors, arms). The
/// tick is [`tick_sense`], [`tick_perceive`] and [`tick_act`] in a row; a caller that feeds
/// the loop from outside (`session::Session`: masks for `perception: External`, commands
/// for `controller: External`) runs them one by one and supplies its inputs in between.
pub fn tick(
    model: &Model,
    state: &mut RunState,
    rig: Option<&mut SensorRig>,
    timers: &mut StageTimers,
) -> Option<Ending> {
    let mut rig = rig;
    tick_sense(model, state, rig.as_deref_mut(), timers)
        .or_else(|| tick_perceive(model, state, rig.as_deref_mut(), timers))
        .or_else(|| tick_act(model, state, rig, timers))
}

/// The first part of a tick: sensors read and the cameras that are due shoot.
pub fn tick_sense(
    model: &Model,
    state: &mut RunState,
    rig: Option<&mut SensorRig>,
    timers: &mut StageTimers,
) -> Option<Ending> {
    let n = state.step;
    let t = state.time_secs(model);
    if state.robots.len() != model.robots.len() {
        return Some(error_ending(mismatch("(any)").to_string()));
    }
    timers.time(Stage::Sense, || sense(model, state));
    if let Some(rig) = rig {
        let captured = timers.time(Stage::Sense, || rig.capture(model, state, n));
        if let Err(e) = captured {
            return Some(error_ending(format!("sensing failed at t={t:.3} s: {e}")));
        }
    }
    None
}

/// The second part of a tick: the frames become masks and maps, and the planners run.
pub fn tick_perceive(
    model: &Model,
    state: &mut RunState,
    rig: Option<&mut SensorRig>,
    timers: &mut StageTimers,
) -> Option<Ending> {
    let t = state.time_secs(model);
    let ctx = context(model, state);
    let mut rig = rig;
    if let Some(rig) = rig.as_deref_mut()
        && let Err(e) = timers.time(Stage::Perceive, || perceive(model, state, rig, &ctx))
    {
        return Some(error_ending(format!(
            "perception failed at t={t:.3} s: {e}"
        )));
    }
    timers.time(Stage::Plan, || plan(model, state, rig, &ctx));
    None
}

/// The last part of a tick: the controllers, the actuators, the physics step and the
/// evaluation at the new step.
pub fn tick_act(
    model: &Model,
    state: &mut RunState,
    rig: Option<&mut SensorRig>,
    timers: &mut StageTimers,
) -> Option<Ending> {
    let ctx = context(model, state);
    if let Err(why) = timers.time(Stage::Control, || control(model, state, rig, &ctx)) {
        return Some(error_ending(why));
    }
    timers.time(Stage::Actuate, || actuate(model, state, &ctx));
    timers.time(Stage::Physics, || {
        state.step += 1;
        let t_next = state.time_secs(model);
        state.world.drive_kinematics(t_next);
        state.world.step();
    });
    timers.time(Stage::Evaluate, || evaluate(model, state, &ctx))
}

fn context<'m>(model: &'m Model, state: &RunState) -> StepContext<'m> {
    StepContext {
        n: state.step,
        dt_secs: model.dt_secs,
        road: model.road.as_ref(),
    }
}

fn error_ending(reason: String) -> Ending {
    Ending {
        outcome: Outcome::Error,
        reason,
    }
}

fn sense(model: &Model, state: &mut RunState) {
    let world = &state.world;
    for (r, s) in model.robots.iter().zip(&mut state.robots) {
        each_kind!(r, s, |m, s| m.sense(s, world), else ());
    }
}

/// Perception: each robot turns its latest frame into masks, maps and estimates.
fn perceive(
    model: &Model,
    state: &mut RunState,
    rig: &mut SensorRig,
    ctx: &StepContext<'_>,
) -> Result<(), crate::Error> {
    for ((r, s), x) in model
        .robots
        .iter()
        .zip(&mut state.robots)
        .zip(&mut rig.scratch)
    {
        each_kind!(r, s, x.as_mut(), |m, s, x| if let Some(x) = x {
            m.perceive(s, x, ctx)?;
        }, else return Err(mismatch(r.name())));
    }
    Ok(())
}

/// Global planning.
fn plan(
    model: &Model,
    state: &mut RunState,
    mut rig: Option<&mut SensorRig>,
    ctx: &StepContext<'_>,
) {
    for (i, (r, s)) in model.robots.iter().zip(&mut state.robots).enumerate() {
        let x = scratch_of(rig.as_deref_mut(), i);
        each_kind!(r, s, x, |m, s, x| m.plan(s, x, ctx), else ());
    }
}

/// Robot `i`'s scratch in the rig, if any.
fn scratch_of(rig: Option<&mut SensorRig>, i: usize) -> Option<&mut crate::robots::RobotScratch> {
    rig.and_then(|rig| rig.scratch.get_mut(i))
        .and_then(Option::as_mut)
}

fn control(
    model: &Model,
    state: &mut RunState,
    mut rig: Option<&mut SensorRig>,
    ctx: &StepContext<'_>,
) -> Result<(), String> {
    let world = &state.world;
    for (i, (r, s)) in model.robots.iter().zip(&mut state.robots).enumerate() {
        let x = scratch_of(rig.as_deref_mut(), i);
        each_kind!(r, s, x, |m, s, x| m.control(s, x, world, ctx)?,
            else return Err(mismatch(r.name()).to_string()));
    }
    Ok(())
}

fn actuate(model: &Model, state: &mut RunState, ctx: &StepContext<'_>) {
    let world = &mut state.world;
    for (r, s) in model.robots.iter().zip(&mut state.robots) {
        each_kind!(r, s, |m, s| m.actuate(s, world, ctx), else ());
    }
}

/// After the physics step: each robot's measurements (at the tick's step `ctx.n`), the
/// divergence check, then metrics and task conditions at the new step.
fn evaluate(model: &Model, state: &mut RunState, ctx: &StepContext<'_>) -> Option<Ending> {
    let world = &state.world;
    for (r, s) in model.robots.iter().zip(&mut state.robots) {
        each_kind!(r, s, |m, s| m.measure(s, world, ctx), else ());
    }
    let t = state.time_secs(model);
    if let Err(d) = state.world.check_finite() {
        return Some(error_ending(format!("diverged: {d} at t={t:.3} s")));
    }
    let after = StepContext {
        n: state.step,
        ..*ctx
    };
    let world = &state.world;
    let mut done = true;
    for (r, s) in model.robots.iter().zip(&mut state.robots) {
        each_kind!(r, s, |m, s| {
            m.evaluate(s, world, &after);
            done &= *m.status(s) != TaskStatus::Running;
        }, else ());
    }
    if done || state.step >= model.total_steps {
        return Some(final_ending(model, state));
    }
    None
}

fn final_ending(model: &Model, state: &RunState) -> Ending {
    let end = model.total_steps as f64 * model.dt_secs;
    let mut failures = Vec::new();
    let mut arms_or_quads = false;
    for (r, s) in model.robots.iter().zip(&state.robots) {
        arms_or_quads |= r.as_rover().is_none();
        let status = each_kind!(r, s, |m, s| m.status(s).clone(),
            else TaskStatus::Failed("its state is of another kind".into()));
        match status {
            TaskStatus::Succeeded(_) => {}
            TaskStatus::Failed(why) => failures.push(format!("robot '{}' {why}", r.name())),
            TaskStatus::Running => failures.push(format!(
                "robot '{}' did not complete its task within the run's {end:.3} s",
                r.name()
            )),
        }
    }
    if failures.is_empty() {
        Ending {
            outcome: Outcome::Success,
            reason: match (model.robots.len(), arms_or_quads) {
                (1, false) => "goal reached".into(),
                (1, true) => "task completed".into(),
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
