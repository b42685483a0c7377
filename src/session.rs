//! A run driven step by step from outside the loop: the library face of roboloop (the
//! Python package is built on it).
//!
//! [`Session::advance`] runs the tick until the loop needs something from the caller, or
//! until the run ends:
//!
//! - [`Input::Mask`]: a robot with `perception: External` took a frame and waits for its
//!   mask ([`Session::set_mask`]); the frame is in [`Session::camera_output`];
//! - [`Input::Command`]: a robot with `controller: External` reached a control instant
//!   and waits for its command ([`Session::set_command`]).
//!
//! Between the two the tick is the engine's own ([`tick_sense`], [`tick_perceive`],
//! [`tick_act`]), so a session whose scenario has no external part gives the run
//! `roboloop run` gives, bit for bit (the trace's SHA-256 is equal; a test checks it).
//!
//! ```no_run
//! use roboloop::robots::Command;
//! use roboloop::session::{Input, Session};
//!
//! let mut session = Session::open("scenes/mr_go_to_goal.ron".as_ref(), Some(3), &[])?;
//! while let Some(input) = session.advance() {
//!     match input {
//!         Input::Command { robot } => session.set_command(
//!             robot,
//!             &Command::Velocity { linear_mps: 0.2, angular_radps: 0.0 },
//!         )?,
//!         Input::Mask { robot } => {
//!             let labels = session.camera_output(robot).map(|c| c.truth.data.clone());
//!             session.set_mask(robot, &labels.unwrap_or_default())?;
//!         }
//!     }
//! }
//! println!("{:?}", session.report().map(|r| &r.reason));
//! # Ok::<(), roboloop::Error>(())
//! ```

use std::path::Path;
use std::time::Instant;

use roboloop_sim::render::BackendChoice;

use crate::engine::model::Model;
use crate::engine::rig::SensorRig;
use crate::engine::state::RunState;
use crate::engine::tick::{Ending, StageTimers, tick_act, tick_perceive, tick_sense};
use crate::error::Error;
use crate::outputs::report::Report;
use crate::outputs::trace::TraceWriter;
use crate::robots::{CameraOutput, Command, Observation, Robot, RobotReport, mismatch};
use crate::run::prepare_with;
use crate::scenario::overrides::Assignment;

/// What the loop waits for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Input {
    /// The mask for robot `robot`'s latest frame (`perception: External`).
    Mask {
        /// The robot's index in the model.
        robot: usize,
    },
    /// A command for robot `robot` (`controller: External`).
    Command {
        /// The robot's index in the model.
        robot: usize,
    },
}

/// Where the current tick stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Before sensing.
    Sense,
    /// Frames taken; masks may be due.
    Masks,
    /// Perceived and planned; commands may be due.
    Commands,
}

/// One run, advanced by the caller.
pub struct Session {
    model: Model,
    state: RunState,
    rig: Option<SensorRig>,
    timers: StageTimers,
    trace: Option<TraceWriter<std::io::Sink>>,
    phase: Phase,
    commanded: Vec<bool>,
    ending: Option<Ending>,
    report: Option<Report>,
    started: Instant,
}

impl Session {
    /// Loads, validates and compiles `path` (with `--set`-style assignments and an
    /// optional seed override), builds the world at t = 0 and the sensor rig.
    pub fn open(path: &Path, seed: Option<u64>, sets: &[Assignment]) -> Result<Self, Error> {
        Self::new(prepare_with(path, seed, sets)?, BackendChoice::Auto)
    }

    /// A session on a compiled model, rendering on `backend`.
    pub fn new(model: Model, backend: BackendChoice) -> Result<Self, Error> {
        let state = RunState::initial(&model)?;
        let rig = SensorRig::new(&model, &state, backend)?;
        let mut trace = TraceWriter::new(&model, std::io::sink()).map_err(trace_error)?;
        if state.step.is_multiple_of(model.trace_period) {
            trace.row(&model, &state).map_err(trace_error)?;
        }
        Ok(Self {
            commanded: vec![false; model.robots.len()],
            model,
            state,
            rig,
            timers: StageTimers::default(),
            trace: Some(trace),
            phase: Phase::Sense,
            ending: None,
            report: None,
            started: Instant::now(),
        })
    }

    /// Runs the loop until it waits for an input (returned), or until the run ends
    /// (`None`; [`Session::report`] then has the report).
    pub fn advance(&mut self) -> Option<Input> {
        loop {
            if self.ending.is_some() {
                return None;
            }
            match self.phase {
                Phase::Sense => {
                    let (model, state, rig) = (&self.model, &mut self.state, self.rig.as_mut());
                    if let Some(e) = tick_sense(model, state, rig, &mut self.timers) {
                        self.end(e);
                        continue;
                    }
                    self.phase = Phase::Masks;
                }
                Phase::Masks => {
                    if let Some(robot) = self.mask_due() {
                        return Some(Input::Mask { robot });
                    }
                    let (model, state, rig) = (&self.model, &mut self.state, self.rig.as_mut());
                    if let Some(e) = tick_perceive(model, state, rig, &mut self.timers) {
                        self.end(e);
                        continue;
                    }
                    self.phase = Phase::Commands;
                }
                Phase::Commands => {
                    if let Some(robot) = self.command_due() {
                        return Some(Input::Command { robot });
                    }
                    let (model, state, rig) = (&self.model, &mut self.state, self.rig.as_mut());
                    let ending = tick_act(model, state, rig, &mut self.timers);
                    self.phase = Phase::Sense;
                    self.commanded.fill(false);
                    let row = self.state.step.is_multiple_of(self.model.trace_period);
                    if (row || ending.is_some())
                        && let Some(trace) = self.trace.as_mut()
                        && let Err(e) = trace.row(&self.model, &self.state)
                    {
                        self.end(error_ending(format!("trace: {e}")));
                        continue;
                    }
                    if let Some(e) = ending {
                        self.end(e);
                    }
                }
            }
        }
    }

    /// Hands robot `robot` a command, used at its next control instant.
    pub fn set_command(&mut self, robot: usize, command: &Command) -> Result<(), Error> {
        let (r, s) = self.robot_mut(robot)?;
        r.set_command(s, command)
            .map_err(|why| Error::Unsupported(format!("set_command: {why}")))?;
        self.commanded[robot] = true;
        Ok(())
    }

    /// Hands robot `robot` the mask of its latest frame: one byte per pixel, row-major,
    /// non-zero for the positive class (floor, road, workpiece).
    pub fn set_mask(&mut self, robot: usize, mask: &[u8]) -> Result<(), Error> {
        let name = self.robot_name(robot)?.to_string();
        let out = self
            .rig
            .as_mut()
            .and_then(|rig| rig.scratch.get_mut(robot))
            .and_then(Option::as_mut)
            .and_then(crate::robots::RobotScratch::camera_output_mut)
            .ok_or_else(|| {
                Error::Unsupported(format!("set_mask: robot '{name}' takes no frames"))
            })?;
        out.set_external_mask(mask)
            .map_err(|why| Error::Unsupported(format!("set_mask: robot '{name}': {why}")))
    }

    /// The compiled model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The state of the run.
    pub fn state(&self) -> &RunState {
        &self.state
    }

    /// Simulated time, seconds.
    pub fn time_secs(&self) -> f64 {
        self.state.time_secs(&self.model)
    }

    /// Robot `robot`'s camera output (latest frame, masks), if it takes frames.
    pub fn camera_output(&self, robot: usize) -> Option<&CameraOutput> {
        self.rig.as_ref()?.camera_output(robot)
    }

    /// What the renderer runs on; `None` when no robot takes frames (no renderer).
    pub fn adapter(&self) -> Option<roboloop_sim::render::AdapterSummary> {
        self.rig.as_ref()?.adapter()
    }

    /// The index of the robot named `name`.
    pub fn robot_index(&self, name: &str) -> Option<usize> {
        self.model.robots.iter().position(|r| r.name() == name)
    }

    /// Robot `robot`'s report as it stands now (outcome so far, running metrics).
    pub fn robot_report(&self, robot: usize) -> Result<RobotReport, Error> {
        let r = self.robot(robot)?;
        let s = &self.state.robots[robot];
        crate::each_kind!(r, s, |m, s| Ok(m.report(s, &self.state.world)),
            else Err(mismatch(r.name())))
    }

    /// Robot `robot`'s pose, velocity and joint readings now.
    pub fn observation(&self, robot: usize) -> Result<Observation, Error> {
        let r = self.robot(robot)?;
        Ok(r.observation(&self.state.robots[robot], &self.state.world))
    }

    /// Whether the run has ended by running out of time (the run's duration, or robot
    /// `robot`'s time limit) rather than by its task's success or failure: Gymnasium's
    /// `truncated`.
    pub fn truncated(&self, robot: usize) -> bool {
        let Some(ending) = &self.ending else {
            return false;
        };
        let Some(r) = self.model.robots.get(robot) else {
            return false;
        };
        let limit = r.time_limit_steps().min(self.model.total_steps);
        ending.outcome == crate::robots::Outcome::Failure && self.state.step >= limit
    }

    /// How the run ended, once it has.
    pub fn ending(&self) -> Option<&Ending> {
        self.ending.as_ref()
    }

    /// The run's report (with the trace's SHA-256), once it has ended.
    pub fn report(&self) -> Option<&Report> {
        self.report.as_ref()
    }

    /// Ends the run now with `reason` (the caller stops it: a Python environment that is
    /// closed or reset), unless it has ended already.
    pub fn stop(&mut self, reason: &str) {
        if self.ending.is_none() {
            self.end(Ending {
                outcome: crate::robots::Outcome::Failure,
                reason: reason.to_string(),
            });
        }
    }

    fn end(&mut self, ending: Ending) {
        let digest = match self.trace.take().map(TraceWriter::finish) {
            Some(Ok((_, digest))) => digest,
            _ => String::new(),
        };
        let wall = self.started.elapsed().as_secs_f64();
        let mut report = Report::new(
            &self.model,
            &self.state,
            &ending,
            &self.timers,
            wall,
            digest,
        );
        if let Some(rig) = &self.rig {
            crate::run::add_calibrations(&self.model, rig, &mut report);
        }
        self.report = Some(report);
        self.ending = Some(ending);
    }

    fn mask_due(&self) -> Option<usize> {
        let rig = self.rig.as_ref()?;
        (0..self.model.robots.len()).find(|&i| {
            rig.camera_output(i)
                .is_some_and(|c| c.external && c.mask_due)
        })
    }

    fn command_due(&self) -> Option<usize> {
        let n = self.state.step;
        self.model
            .robots
            .iter()
            .zip(&self.state.robots)
            .zip(&self.commanded)
            .position(|((r, s), done)| !done && r.wants_command(s, n))
    }

    fn robot(&self, robot: usize) -> Result<&crate::robots::RobotModel, Error> {
        self.model.robots.get(robot).ok_or_else(|| {
            Error::Unsupported(format!(
                "robot index {robot} is out of range: the scenario has {} robots",
                self.model.robots.len()
            ))
        })
    }

    fn robot_name(&self, robot: usize) -> Result<&str, Error> {
        self.robot(robot).map(|r| r.name())
    }

    fn robot_mut(
        &mut self,
        robot: usize,
    ) -> Result<(&crate::robots::RobotModel, &mut crate::robots::RobotState), Error> {
        self.robot(robot)?;
        Ok((&self.model.robots[robot], &mut self.state.robots[robot]))
    }
}

fn trace_error(e: std::io::Error) -> Error {
    Error::Io {
        path: "trace.csv".into(),
        source: e,
    }
}

fn error_ending(reason: String) -> Ending {
    Ending {
        outcome: crate::robots::Outcome::Error,
        reason,
    }
}
