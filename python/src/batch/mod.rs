//! [`Batch`]: several runs of one scenario stepped together in parallel.

mod rows;

use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use crate::convert::{array, frame, metrics, observation, report_json, robot_report_json, robots};
use crate::env::Env;
use rows::{Buffers, Dims, Rows, fill_rows, pick, writable};

/// Several runs of one scenario (one seed each), stepped together in parallel.
#[pyclass(module = "roboloop._native")]
pub(crate) struct Batch {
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
