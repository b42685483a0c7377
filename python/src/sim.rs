//! [`Sim`]: one run of a scenario, advanced from Python.

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use roboloop::session::Input;

use crate::convert::{
    frame, metrics, observation, observe, report_json, robot_report_json, robots,
};
use crate::env::Env;

/// One run of a scenario, advanced from Python.
#[pyclass(module = "roboloop._native")]
pub(crate) struct Sim {
    env: Env,
}

#[pymethods]
impl Sim {
    /// Opens `scenario` (a path) with an optional seed and `--set`-style assignments
    /// (field path, value as written on the command line). Errors name the file, line and
    /// field (`ValueError`).
    #[new]
    #[pyo3(signature = (scenario, seed=None, sets=Vec::new()))]
    fn new(
        py: Python<'_>,
        scenario: String,
        seed: Option<u64>,
        sets: Vec<(String, String)>,
    ) -> PyResult<Self> {
        let env = py.detach(|| Env::open(&scenario, seed, &sets))?;
        Ok(Self { env })
    }

    /// Runs until the loop waits for an input: `("mask", robot)` or `("command", robot)`;
    /// `None` once the run has ended. The GIL is released meanwhile.
    fn advance(&mut self, py: Python<'_>) -> Option<(&'static str, usize)> {
        let session = &mut self.env.session;
        py.detach(|| session.advance()).map(|input| match input {
            Input::Mask { robot } => ("mask", robot),
            Input::Command { robot } => ("command", robot),
        })
    }

    /// Hands robot `robot` a command: `kind` is velocity, wheels, quad_velocity,
    /// quad_position or twist; `values` its numbers in the scenario's units.
    fn set_command(
        &mut self,
        robot: usize,
        kind: &str,
        values: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<()> {
        let values = values
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        self.env.command(robot, kind, values)
    }

    /// Hands robot `robot` the mask of its latest frame: (height, width) uint8,
    /// non-zero for the positive class.
    fn set_mask(&mut self, robot: usize, mask: PyReadonlyArray2<'_, u8>) -> PyResult<()> {
        self.env.robot(robot)?;
        let shape = mask.shape().to_vec();
        let data = mask
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        if let Some(out) = self.env.session.camera_output(robot) {
            let (w, h) = (out.frame.width as usize, out.frame.height as usize);
            if shape != [h, w] {
                return Err(PyValueError::new_err(format!(
                    "the mask is {shape:?}; the frame is [{h}, {w}] (height, width)"
                )));
            }
        }
        self.env
            .session
            .set_mask(robot, data)
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Robot `robot`'s latest frame: color (H, W, 3) uint8, depth (H, W) float32
    /// (metres, inf beyond the far plane), labels (H, W) uint8 class ids, mask (H, W)
    /// uint8 (what the loop used), K, world_from_camera; `None` without a camera.
    fn frame<'py>(&self, py: Python<'py>, robot: usize) -> PyResult<Option<Bound<'py, PyDict>>> {
        frame(py, &self.env, robot)
    }

    /// `observation` and, once the camera has shot, `frame`'s color, depth, labels and
    /// mask, in one dict: what an environment's step returns.
    fn observe<'py>(&self, py: Python<'py>, robot: usize) -> PyResult<Bound<'py, PyDict>> {
        observe(py, &self.env, robot)
    }

    /// Robot `robot`'s pose, velocity, joints and wrench (see `roboloop.robots.Observation`).
    fn observation<'py>(&self, py: Python<'py>, robot: usize) -> PyResult<Bound<'py, PyDict>> {
        observation(py, &self.env, robot)
    }

    /// Each robot: name, kind, controller, control rate, camera, commands and bounds.
    fn robots<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        robots(py, &self.env)
    }

    /// The report as JSON once the run has ended, else `None`.
    fn report(&self) -> PyResult<Option<String>> {
        report_json(&self.env)
    }

    /// Robot `robot`'s report as it stands, as JSON.
    fn robot_report(&self, robot: usize) -> PyResult<String> {
        robot_report_json(&self.env, robot)
    }

    /// Robot `robot`'s running metrics, by name.
    fn metrics<'py>(&self, py: Python<'py>, robot: usize) -> PyResult<Bound<'py, PyDict>> {
        metrics(py, &self.env, robot)
    }

    /// Whether the run ended by running out of time (Gymnasium's `truncated`).
    fn truncated(&self, robot: usize) -> bool {
        self.env.session.truncated(robot)
    }

    /// Simulated time, seconds.
    #[getter]
    fn time_secs(&self) -> f64 {
        self.env.session.time_secs()
    }

    /// What the renderer runs on: name, backend, device_type (`Cpu` for llvmpipe) and
    /// driver; `None` when no robot takes frames.
    fn adapter<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(a) = self.env.session.adapter() else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("name", a.name)?;
        d.set_item("backend", a.backend)?;
        d.set_item("device_type", a.device_type)?;
        d.set_item("driver", a.driver)?;
        Ok(Some(d))
    }

    /// The run's seed (the scenario's, unless one was given).
    #[getter]
    fn seed(&self) -> u64 {
        self.env.session.model().scenario.seed
    }

    /// Physics steps taken.
    #[getter]
    fn step(&self) -> u64 {
        self.env.session.state().step
    }

    /// Ends the run now (a failure with `reason`), unless it has ended.
    fn stop(&mut self, reason: &str) {
        self.env.session.stop(reason);
    }
}
