//! One environment (a [`Session`]) and the commands it takes from Python.

use std::path::PathBuf;

use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use roboloop::robots::{Command, RobotModel};
use roboloop::scenario::overrides::Assignment;
use roboloop::session::{Input, Session};

/// One environment: its session and what it was opened from.
pub(crate) struct Env {
    pub(crate) session: Session,
}

impl Env {
    pub(crate) fn open(
        scenario: &str,
        seed: Option<u64>,
        sets: &[(String, String)],
    ) -> PyResult<Self> {
        let sets: Vec<Assignment> = sets
            .iter()
            .map(|(path, value)| Assignment {
                path: path.clone(),
                value: value.clone(),
            })
            .collect();
        let session = Session::open(&PathBuf::from(scenario), seed, &sets)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self { session })
    }

    pub(crate) fn robot(&self, robot: usize) -> PyResult<&RobotModel> {
        self.session.model().robots.get(robot).ok_or_else(|| {
            PyIndexError::new_err(format!(
                "robot index {robot} is out of range: the scenario has {} robots",
                self.session.model().robots.len()
            ))
        })
    }

    /// Hands robot `robot` the command `kind` with `values`.
    pub(crate) fn command(&mut self, robot: usize, kind: &str, values: &[f64]) -> PyResult<()> {
        let command = command_of(kind, values)?;
        self.robot(robot)?;
        self.session
            .set_command(robot, &command)
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Advances until robot `robot` waits for a command or the run ends; `Err` when some
    /// robot waits for a mask (a vector environment has no Python perception).
    pub(crate) fn advance_to_command(&mut self, robot: usize) -> Result<bool, String> {
        match self.session.advance() {
            None => Ok(false),
            Some(Input::Command { robot: r }) if r == robot => Ok(true),
            Some(Input::Command { robot: r }) => Err(format!(
                "robot {r} has an External controller too; an environment drives one robot"
            )),
            Some(Input::Mask { robot: r }) => Err(format!(
                "robot {r} has perception External; a vector environment runs its \
                 perception in Rust (labels or a model file)"
            )),
        }
    }
}

/// A command from its kind's name and its numbers.
pub(crate) fn command_of(kind: &str, v: &[f64]) -> PyResult<Command> {
    let want = |n: usize| -> PyResult<()> {
        if v.len() == n {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "a '{kind}' command has {n} values, not {}",
                v.len()
            )))
        }
    };
    let command = match kind {
        "velocity" => {
            want(2)?;
            Command::Velocity {
                linear_mps: v[0],
                angular_radps: v[1],
            }
        }
        "wheels" => {
            want(2)?;
            Command::Wheels {
                left_radps: v[0],
                right_radps: v[1],
            }
        }
        "quad_velocity" => {
            want(4)?;
            Command::QuadVelocity {
                velocity_mps: [v[0], v[1], v[2]],
                yaw_rate_radps: v[3],
            }
        }
        "quad_position" => {
            want(4)?;
            Command::QuadPosition {
                position_m: [v[0], v[1], v[2]],
                yaw_rad: v[3],
            }
        }
        "twist" => {
            want(6)?;
            Command::ArmTwist {
                linear_mps: [v[0], v[1], v[2]],
                angular_radps: [v[3], v[4], v[5]],
            }
        }
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown command kind '{other}': velocity, wheels (rover), quad_velocity, \
                 quad_position (quadrotor) or twist (arm)"
            )));
        }
    };
    command.check_finite().map_err(PyValueError::new_err)?;
    Ok(command)
}
