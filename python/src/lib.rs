//! `roboloop._native`: the Python package's native module.
//!
//! [`Sim`] wraps one [`roboloop::session::Session`]; [`Batch`] holds several and steps
//! them in parallel (rayon, with the GIL released). The Gymnasium environments in
//! `pysrc/roboloop/` are written in Python on top of these two classes.
//!
//! Frames come out as fresh NumPy arrays: one copy out of the renderer's buffer (which the
//! next frame overwrites), moved into NumPy without a second one.

use std::path::PathBuf;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;
use roboloop::robots::{Command, RobotModel};
use roboloop::scenario::overrides::Assignment;
use roboloop::scenario::{ControllerSpec, PerceptionSpec};
use roboloop::session::{Input, Session};

/// One environment: its session and what it was opened from.
struct Env {
    session: Session,
}

impl Env {
    fn open(scenario: &str, seed: Option<u64>, sets: &[(String, String)]) -> PyResult<Self> {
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

    fn robot(&self, robot: usize) -> PyResult<&RobotModel> {
        self.session.model().robots.get(robot).ok_or_else(|| {
            PyIndexError::new_err(format!(
                "robot index {robot} is out of range: the scenario has {} robots",
                self.session.model().robots.len()
            ))
        })
    }

    /// Hands robot `robot` the command `kind` with `values`.
    fn command(&mut self, robot: usize, kind: &str, values: &[f64]) -> PyResult<()> {
        let command = command_of(kind, values)?;
        self.robot(robot)?;
        self.session
            .set_command(robot, &command)
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Advances until robot `robot` waits for a command or the run ends; `Err` when some
    /// robot waits for a mask (a vector environment has no Python perception).
    fn advance_to_command(&mut self, robot: usize) -> Result<bool, String> {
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
fn command_of(kind: &str, v: &[f64]) -> PyResult<Command> {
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

/// A flat vector as a NumPy array of `shape`.
fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let flat = PyArray1::from_vec(py, data);
    Ok(flat.reshape(shape.to_vec())?.into_any())
}

/// Robot `robot`'s latest frame as a dict of arrays, or `None` without a camera output.
fn frame<'py>(py: Python<'py>, env: &Env, robot: usize) -> PyResult<Option<Bound<'py, PyDict>>> {
    env.robot(robot)?;
    let Some(out) = env.session.camera_output(robot) else {
        return Ok(None);
    };
    let f = &out.frame;
    let (w, h) = (f.width as usize, f.height as usize);
    let d = PyDict::new(py);
    let rgb: Vec<u8> = f
        .color_rgba
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    d.set_item("color", array(py, rgb, &[h, w, 3])?)?;
    d.set_item("depth", array(py, f.depth_m.clone(), &[h, w])?)?;
    d.set_item("labels", array(py, f.class_id.clone(), &[h, w])?)?;
    let mask = if out.floor.data.len() == w * h {
        out.floor.data.clone()
    } else {
        vec![0; w * h]
    };
    d.set_item("mask", array(py, mask, &[h, w])?)?;
    let k = &f.intrinsics;
    d.set_item(
        "K",
        array(
            py,
            vec![k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            &[3, 3],
        )?,
    )?;
    let m = f.world_from_camera.to_homogeneous();
    let rows: Vec<f64> = (0..4)
        .flat_map(|r| (0..4).map(move |c| m[(r, c)]))
        .collect();
    d.set_item("world_from_camera", array(py, rows, &[4, 4])?)?;
    d.set_item("frames", out.frames)?;
    d.set_item("width", w)?;
    d.set_item("height", h)?;
    Ok(Some(d))
}

/// Robot `robot`'s observation (pose, velocity, joints, wrench) as a dict of arrays.
fn observation<'py>(py: Python<'py>, env: &Env, robot: usize) -> PyResult<Bound<'py, PyDict>> {
    let o = env
        .session
        .observation(robot)
        .map_err(|e| PyIndexError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    d.set_item("pose", array(py, o.pose.to_vec(), &[7])?)?;
    d.set_item("velocity", array(py, o.velocity.to_vec(), &[6])?)?;
    let n = o.joints.len();
    d.set_item("joints", array(py, o.joints, &[n])?)?;
    d.set_item("wrench", array(py, o.wrench.to_vec(), &[6])?)?;
    Ok(d)
}

/// What a Python environment needs to know about each robot: names, kinds, the camera,
/// what it takes, and its command bounds.
fn robots<'py>(py: Python<'py>, env: &Env) -> PyResult<Bound<'py, PyList>> {
    let model = env.session.model();
    let list = PyList::empty(py);
    for (i, r) in model.robots.iter().enumerate() {
        let d = PyDict::new(py);
        d.set_item("name", r.name())?;
        let spec = model.scenario.robots.iter().find(|s| s.name == r.name());
        let (controller, rate_hz) = match spec.map(|s| &s.controller) {
            Some(ControllerSpec::External(e)) => ("External", Some(e.rate_hz)),
            Some(ControllerSpec::Navigation(n)) => ("Navigation", Some(n.rate_hz)),
            Some(ControllerSpec::GoToGoal { rate_hz, .. }) => ("GoToGoal", Some(*rate_hz)),
            Some(ControllerSpec::RoadFollowing(f)) => ("RoadFollowing", Some(f.guidance_rate_hz)),
            Some(ControllerSpec::PegInHole) => ("PegInHole", None),
            None => ("", None),
        };
        d.set_item("controller", controller)?;
        d.set_item("control_rate_hz", rate_hz)?;
        let perception = match spec.map(|s| &s.perception) {
            Some(PerceptionSpec::Model { .. }) => "Model",
            Some(PerceptionSpec::External) => "External",
            _ => "GroundTruth",
        };
        d.set_item("perception", perception)?;
        let reward = spec
            .and_then(|s| s.task.reward.as_ref())
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        d.set_item("reward", reward)?;
        let commands = PyDict::new(py);
        match r {
            RobotModel::Rover(m) => {
                d.set_item("kind", "rover")?;
                let p = &m.params;
                let wheel = p.max_wheel_speed_radps;
                let v = wheel * p.wheel_radius_m;
                let w = 2.0 * v / p.track_width_m;
                commands.set_item("velocity", (vec![-v, -w], vec![v, w]))?;
                commands.set_item("wheels", (vec![-wheel, -wheel], vec![wheel, wheel]))?;
            }
            RobotModel::Quadrotor(m) => {
                d.set_item("kind", "quadrotor")?;
                let p = &m.px4;
                let (xy, up, dn) = (p.mpc_xy_vel_max, p.mpc_z_vel_max_up, p.mpc_z_vel_max_dn);
                let yaw = p.mc_yawrate_max.to_radians();
                commands.set_item(
                    "quad_velocity",
                    (vec![-xy, -xy, -dn, -yaw], vec![xy, xy, up, yaw]),
                )?;
                let big = 1e5;
                let pi = std::f64::consts::PI;
                commands.set_item(
                    "quad_position",
                    (vec![-big, -big, 0.0, -pi], vec![big, big, big, pi]),
                )?;
            }
            RobotModel::Arm(_) => {
                d.set_item("kind", "arm")?;
                let (v, w) = (0.25, 1.0);
                commands.set_item(
                    "twist",
                    (vec![-v, -v, -v, -w, -w, -w], vec![v, v, v, w, w, w]),
                )?;
            }
        }
        d.set_item("commands", commands)?;
        if let Some(c) = r.camera() {
            let cam = PyDict::new(py);
            cam.set_item("width", c.spec.width_px)?;
            cam.set_item("height", c.spec.height_px)?;
            cam.set_item("fov_deg", c.spec.fov_deg)?;
            cam.set_item("rate_hz", c.spec.rate_hz)?;
            cam.set_item("far_m", c.spec.far_m)?;
            d.set_item("camera", cam)?;
        } else {
            d.set_item("camera", py.None())?;
        }
        d.set_item(
            "joints",
            env.session
                .observation(i)
                .map(|o| o.joints.len())
                .unwrap_or(0),
        )?;
        list.append(d)?;
    }
    Ok(list)
}

fn report_json(env: &Env) -> PyResult<Option<String>> {
    env.session
        .report()
        .map(serde_json::to_string)
        .transpose()
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Robot `robot`'s running metrics as a dict (no JSON round trip: the environments read
/// them every step).
fn metrics<'py>(py: Python<'py>, env: &Env, robot: usize) -> PyResult<Bound<'py, PyDict>> {
    let r = env
        .session
        .robot_report(robot)
        .map_err(|e| PyIndexError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    for (k, v) in &r.metrics {
        d.set_item(k, v)?;
    }
    Ok(d)
}

fn robot_report_json(env: &Env, robot: usize) -> PyResult<String> {
    let r = env
        .session
        .robot_report(robot)
        .map_err(|e| PyIndexError::new_err(e.to_string()))?;
    serde_json::to_string(&r).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// One run of a scenario, advanced from Python.
#[pyclass(module = "roboloop._native")]
struct Sim {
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

/// Several runs of one scenario (one seed each), stepped together in parallel.
#[pyclass(module = "roboloop._native")]
struct Batch {
    envs: Vec<Env>,
    waiting: Vec<bool>,
    scenario: String,
    sets: Vec<(String, String)>,
    robot: usize,
}

#[pymethods]
impl Batch {
    /// Opens `scenario` once per seed, driving robot `robot` of each, and advances each to
    /// its first command (`waiting` tells which wait for one).
    #[new]
    #[pyo3(signature = (scenario, seeds, robot, sets=Vec::new()))]
    fn new(
        py: Python<'_>,
        scenario: String,
        seeds: Vec<u64>,
        robot: usize,
        sets: Vec<(String, String)>,
    ) -> PyResult<Self> {
        let opened = py.detach(|| {
            seeds
                .par_iter()
                .map(|&s| -> PyResult<(Env, bool)> {
                    let mut env = Env::open(&scenario, Some(s), &sets)?;
                    let waiting = env
                        .advance_to_command(robot)
                        .map_err(PyValueError::new_err)?;
                    Ok((env, waiting))
                })
                .collect::<PyResult<Vec<_>>>()
        })?;
        let (envs, waiting) = opened.into_iter().unzip();
        Ok(Self {
            envs,
            waiting,
            scenario,
            sets,
            robot,
        })
    }

    /// Per environment, whether it waits for a command (after opening).
    fn waiting(&self) -> Vec<bool> {
        self.waiting.clone()
    }

    /// The number of environments.
    fn __len__(&self) -> usize {
        self.envs.len()
    }

    /// Reopens environment `i` with `seed` and advances it to its first command;
    /// returns whether it waits for one (False: it ended at once).
    fn reset(&mut self, py: Python<'_>, i: usize, seed: u64) -> PyResult<bool> {
        if i >= self.envs.len() {
            return Err(PyIndexError::new_err(format!(
                "environment {i} of {}",
                self.envs.len()
            )));
        }
        let (scenario, sets, robot) = (&self.scenario, &self.sets, self.robot);
        let env = &mut self.envs[i];
        py.detach(|| -> PyResult<bool> {
            *env = Env::open(scenario, Some(seed), sets)?;
            env.advance_to_command(robot).map_err(PyValueError::new_err)
        })
    }

    /// Reopens every environment, environment `i` with `seeds[i]`, in parallel, and
    /// advances each to its first command (see `reset`).
    fn reset_all(&mut self, py: Python<'_>, seeds: Vec<u64>) -> PyResult<Vec<bool>> {
        if seeds.len() != self.envs.len() {
            return Err(PyValueError::new_err(format!(
                "{} seeds for {} environments",
                seeds.len(),
                self.envs.len()
            )));
        }
        let (scenario, sets, robot) = (&self.scenario, &self.sets, self.robot);
        let envs = &mut self.envs;
        py.detach(|| {
            envs.par_iter_mut()
                .zip(seeds.par_iter())
                .map(|(env, &seed)| -> PyResult<bool> {
                    *env = Env::open(scenario, Some(seed), sets)?;
                    env.advance_to_command(robot).map_err(PyValueError::new_err)
                })
                .collect::<PyResult<Vec<_>>>()
        })
    }

    /// Hands every environment `i` with `active[i]` its row of `actions` (kind `kind`),
    /// then advances them all in parallel to their next command; returns, per environment,
    /// whether it waits for one (False: its run has ended).
    fn step(
        &mut self,
        py: Python<'_>,
        kind: &str,
        actions: PyReadonlyArray2<'_, f64>,
        active: Vec<bool>,
    ) -> PyResult<Vec<bool>> {
        let n = self.envs.len();
        let shape = actions.shape().to_vec();
        if shape[0] != n || active.len() != n {
            return Err(PyValueError::new_err(format!(
                "{} actions and {} flags for {n} environments",
                shape[0],
                active.len()
            )));
        }
        let data = actions
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let width = shape[1];
        let robot = self.robot;
        for (i, env) in self.envs.iter_mut().enumerate() {
            if active[i] {
                env.command(robot, kind, &data[i * width..(i + 1) * width])?;
            }
        }
        let envs = &mut self.envs;
        let go = |(env, &go): (&mut Env, &bool)| {
            if go {
                env.advance_to_command(robot)
            } else {
                Ok(false)
            }
        };
        let out = py.detach(|| {
            // One world steps on the calling thread: a hand-off to rayon costs more than
            // nothing when there is nothing to run beside it.
            if envs.len() == 1 {
                envs.iter_mut()
                    .zip(active.iter())
                    .map(go)
                    .collect::<Vec<_>>()
            } else {
                envs.par_iter_mut()
                    .zip(active.par_iter())
                    .map(go)
                    .collect::<Vec<_>>()
            }
        });
        out.into_iter()
            .collect::<Result<Vec<_>, _>>()
            .map_err(PyValueError::new_err)
    }

    /// Every environment's observation of the driven robot, stacked along a first axis of
    /// length `len(batch)`: pose (n, 7), velocity (n, 6), joints (n, J), wrench (n, 6),
    /// and with a camera color (n, H, W, 3), depth, labels and mask (n, H, W). The arrays
    /// are filled in parallel with the GIL released, one copy out of each renderer's
    /// buffer; an environment without a frame yet gives zeros.
    fn observe_all<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dims = self.dims()?;
        let mut bufs = Buffers::zeros(&dims);
        let (envs, robot) = (&mut self.envs, self.robot);
        py.detach(|| fill_rows(envs, robot, &dims, bufs.rows()));
        let Dims {
            n, joints, w, h, ..
        } = dims;
        let d = PyDict::new(py);
        d.set_item("pose", array(py, bufs.pose, &[n, 7])?)?;
        d.set_item("velocity", array(py, bufs.velocity, &[n, 6])?)?;
        bufs.joints.truncate(n * joints);
        d.set_item("joints", array(py, bufs.joints, &[n, joints])?)?;
        d.set_item("wrench", array(py, bufs.wrench, &[n, 6])?)?;
        if dims.camera {
            d.set_item("color", array(py, bufs.color, &[n, h, w, 3])?)?;
            d.set_item("depth", array(py, bufs.depth, &[n, h, w])?)?;
            d.set_item("labels", array(py, bufs.labels, &[n, h, w])?)?;
            d.set_item("mask", array(py, bufs.mask, &[n, h, w])?)?;
        }
        Ok(d)
    }

    /// As `observe_all`, into the caller's arrays: `out` maps some of its keys to
    /// C-contiguous writable arrays of its shapes and dtypes (a processes vector
    /// environment's shared memory). Keys it leaves out are not returned.
    fn observe_into(&mut self, py: Python<'_>, out: &Bound<'_, PyDict>) -> PyResult<()> {
        let dims = self.dims()?;
        let mut scratch = Buffers::zeros(&dims);
        let Dims {
            n, joints, w, h, ..
        } = dims;
        let mut pose = writable::<f64>(out, "pose", &[n, 7])?;
        let mut velocity = writable::<f64>(out, "velocity", &[n, 6])?;
        let mut joint_rows = writable::<f64>(out, "joints", &[n, joints])?;
        let mut wrench = writable::<f64>(out, "wrench", &[n, 6])?;
        let mut color = writable::<u8>(out, "color", &[n, h, w, 3])?;
        let mut depth = writable::<f32>(out, "depth", &[n, h, w])?;
        let mut labels = writable::<u8>(out, "labels", &[n, h, w])?;
        let mut mask = writable::<u8>(out, "mask", &[n, h, w])?;
        let rows = Rows {
            pose: pick(&mut pose, &mut scratch.pose[..])?,
            velocity: pick(&mut velocity, &mut scratch.velocity[..])?,
            joints: pick(&mut joint_rows, &mut scratch.joints[..])?,
            wrench: pick(&mut wrench, &mut scratch.wrench[..])?,
            color: pick(&mut color, &mut scratch.color[..])?,
            depth: pick(&mut depth, &mut scratch.depth[..])?,
            labels: pick(&mut labels, &mut scratch.labels[..])?,
            mask: pick(&mut mask, &mut scratch.mask[..])?,
        };
        let (envs, robot) = (&mut self.envs, self.robot);
        py.detach(|| fill_rows(envs, robot, &dims, rows));
        Ok(())
    }

    /// Every environment's driven robot's running metric `name` (0 where it has none).
    fn metric_all(&self, name: &str) -> Vec<f64> {
        self.envs
            .iter()
            .map(|env| {
                env.session
                    .robot_report(self.robot)
                    .ok()
                    .and_then(|r| r.metrics.get(name).copied())
                    .unwrap_or(0.0)
            })
            .collect()
    }

    /// Environment `i`'s frame of the driven robot (see `Sim.frame`).
    fn frame<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Option<Bound<'py, PyDict>>> {
        frame(py, self.env(i)?, self.robot)
    }

    /// Environment `i`'s observation of the driven robot (see `Sim.observation`).
    fn observation<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        observation(py, self.env(i)?, self.robot)
    }

    /// Environment `i`'s robots (see `Sim.robots`).
    fn robots<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyList>> {
        robots(py, self.env(i)?)
    }

    /// Environment `i`'s report as JSON once its run has ended.
    fn report(&self, i: usize) -> PyResult<Option<String>> {
        report_json(self.env(i)?)
    }

    /// Environment `i`'s driven robot's report as it stands, as JSON.
    fn robot_report(&self, i: usize) -> PyResult<String> {
        robot_report_json(self.env(i)?, self.robot)
    }

    /// Environment `i`'s driven robot's running metrics, by name.
    fn metrics<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        metrics(py, self.env(i)?, self.robot)
    }

    /// Whether environment `i`'s run ended by running out of time.
    fn truncated(&self, i: usize) -> PyResult<bool> {
        Ok(self.env(i)?.session.truncated(self.robot))
    }
}

/// The sizes of a batch's observation rows.
struct Dims {
    n: usize,
    joints: usize,
    w: usize,
    h: usize,
    camera: bool,
}

impl Dims {
    /// Rows of at least one element, so that every zipped iterator has `n` rows.
    fn row_joints(&self) -> usize {
        self.joints.max(1)
    }
    fn row_px(&self) -> usize {
        (self.w * self.h).max(1)
    }
}

/// Owned observation buffers for every environment of a batch.
struct Buffers {
    pose: Vec<f64>,
    velocity: Vec<f64>,
    joints: Vec<f64>,
    wrench: Vec<f64>,
    color: Vec<u8>,
    depth: Vec<f32>,
    labels: Vec<u8>,
    mask: Vec<u8>,
}

impl Buffers {
    fn zeros(d: &Dims) -> Self {
        let (n, jn, pn) = (d.n, d.row_joints(), d.row_px());
        Self {
            pose: vec![0.0; n * 7],
            velocity: vec![0.0; n * 6],
            joints: vec![0.0; n * jn],
            wrench: vec![0.0; n * 6],
            color: vec![0; n * pn * 3],
            depth: vec![0.0; n * pn],
            labels: vec![0; n * pn],
            mask: vec![0; n * pn],
        }
    }

    fn rows(&mut self) -> Rows<'_> {
        Rows {
            pose: &mut self.pose,
            velocity: &mut self.velocity,
            joints: &mut self.joints,
            wrench: &mut self.wrench,
            color: &mut self.color,
            depth: &mut self.depth,
            labels: &mut self.labels,
            mask: &mut self.mask,
        }
    }
}

/// Where [`fill_rows`] writes: each slice holds `n` rows.
struct Rows<'a> {
    pose: &'a mut [f64],
    velocity: &'a mut [f64],
    joints: &'a mut [f64],
    wrench: &'a mut [f64],
    color: &'a mut [u8],
    depth: &'a mut [f32],
    labels: &'a mut [u8],
    mask: &'a mut [u8],
}

/// One environment and its rows, as [`fill_rows`] zips them.
type Row<'a> = (
    (
        (
            (
                (
                    (((&'a mut Env, &'a mut [f64]), &'a mut [f64]), &'a mut [f64]),
                    &'a mut [f64],
                ),
                &'a mut [u8],
            ),
            &'a mut [f32],
        ),
        &'a mut [u8],
    ),
    &'a mut [u8],
);

/// Fills every environment's rows of `r` with robot `robot`'s observation and frame, in
/// parallel for more than one environment (an environment without a frame keeps zeros).
fn fill_rows(envs: &mut [Env], robot: usize, d: &Dims, r: Rows<'_>) {
    let (w, h, px) = (d.w, d.h, d.w * d.h);
    let (jn, pn) = (d.row_joints(), d.row_px());
    let fill = |((((((((env, pose), vel), jo), wr), color), depth), labels), mask): Row<'_>| {
        if let Ok(o) = env.session.observation(robot) {
            pose.copy_from_slice(&o.pose);
            vel.copy_from_slice(&o.velocity);
            if o.joints.len() == jo.len() {
                jo.copy_from_slice(&o.joints);
            }
            wr.copy_from_slice(&o.wrench);
        }
        let Some(out) = env.session.camera_output(robot) else {
            return;
        };
        let f = &out.frame;
        if px == 0 || (f.width as usize, f.height as usize) != (w, h) || f.depth_m.len() != px {
            return;
        }
        for (dst, src) in color.chunks_exact_mut(3).zip(f.color_rgba.chunks_exact(4)) {
            dst.copy_from_slice(&src[..3]);
        }
        depth.copy_from_slice(&f.depth_m);
        labels.copy_from_slice(&f.class_id);
        if out.floor.data.len() == px {
            mask.copy_from_slice(&out.floor.data);
        }
    };
    let rows: Vec<Row<'_>> = envs
        .iter_mut()
        .zip(r.pose.chunks_mut(7))
        .zip(r.velocity.chunks_mut(6))
        .zip(r.joints.chunks_mut(jn))
        .zip(r.wrench.chunks_mut(6))
        .zip(r.color.chunks_mut(pn * 3))
        .zip(r.depth.chunks_mut(pn))
        .zip(r.labels.chunks_mut(pn))
        .zip(r.mask.chunks_mut(pn))
        .collect();
    // One environment on the calling thread: a hand-off to rayon costs more than nothing.
    if rows.len() == 1 {
        rows.into_iter().for_each(fill);
    } else {
        rows.into_par_iter().for_each(fill);
    }
}

/// The slice of a caller's array, or `fallback` where there is none or its rows are
/// empty (no joints, no camera).
fn pick<'a, T: numpy::Element>(
    a: &'a mut Option<numpy::PyReadwriteArrayDyn<'_, T>>,
    fallback: &'a mut [T],
) -> PyResult<&'a mut [T]> {
    match a {
        Some(a) if a.len() > 0 => a
            .as_slice_mut()
            .map_err(|e| PyValueError::new_err(e.to_string())),
        _ => Ok(fallback),
    }
}

/// `out[key]` as a writable array of `shape` and dtype `T`, or `None` when `out` has no
/// such key.
fn writable<'py, T: numpy::Element>(
    out: &Bound<'py, PyDict>,
    key: &str,
    shape: &[usize],
) -> PyResult<Option<numpy::PyReadwriteArrayDyn<'py, T>>> {
    let Some(item) = out.get_item(key)? else {
        return Ok(None);
    };
    let a = item
        .extract::<numpy::PyReadwriteArrayDyn<'py, T>>()
        .map_err(|_| {
            PyValueError::new_err(format!(
                "out[{key:?}] must be a writable array of dtype {}",
                std::any::type_name::<T>()
            ))
        })?;
    if a.shape() != shape {
        return Err(PyValueError::new_err(format!(
            "out[{key:?}] has shape {:?}; the batch's is {shape:?}",
            a.shape()
        )));
    }
    Ok(Some(a))
}

impl Batch {
    /// The sizes of this batch's observation rows (from its first environment: every
    /// environment runs the same scenario).
    fn dims(&self) -> PyResult<Dims> {
        let first = self.env(0)?;
        let camera = first
            .robot(self.robot)?
            .camera()
            .map(|c| (c.spec.width_px as usize, c.spec.height_px as usize));
        let joints = first
            .session
            .observation(self.robot)
            .map_err(|e| PyIndexError::new_err(e.to_string()))?
            .joints
            .len();
        let (w, h) = camera.unwrap_or((0, 0));
        Ok(Dims {
            n: self.envs.len(),
            joints,
            w,
            h,
            camera: camera.is_some(),
        })
    }

    fn env(&self, i: usize) -> PyResult<&Env> {
        self.envs
            .get(i)
            .ok_or_else(|| PyIndexError::new_err(format!("environment {i} of {}", self.envs.len())))
    }
}

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Sim>()?;
    m.add_class::<Batch>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
