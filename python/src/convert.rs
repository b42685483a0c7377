//! An environment's frames, observations, robots and reports as Python objects.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyIndexError, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use roboloop::robots::{CameraOutput, RobotModel};
use roboloop::scenario::{ControllerSpec, PerceptionSpec};

use crate::env::Env;

/// A flat vector as a NumPy array of `shape`.
pub(crate) fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let flat = PyArray1::from_vec(py, data);
    Ok(flat.reshape(shape.to_vec())?.into_any())
}

/// Robot `robot`'s latest frame as a dict of arrays, or `None` without a camera output.
pub(crate) fn frame<'py>(
    py: Python<'py>,
    env: &Env,
    robot: usize,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    env.robot(robot)?;
    let Some(out) = env.session.camera_output(robot) else {
        return Ok(None);
    };
    let f = &out.frame;
    let (w, h) = (f.width as usize, f.height as usize);
    let d = PyDict::new(py);
    images(py, &d, out)?;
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

/// A camera output's colour (H, W, 3), depth, labels and mask (H, W) as fresh arrays in `d`.
fn images(py: Python<'_>, d: &Bound<'_, PyDict>, out: &CameraOutput) -> PyResult<()> {
    let f = &out.frame;
    let (w, h) = (f.width as usize, f.height as usize);
    d.set_item("color", array(py, f.color_rgb(), &[h, w, 3])?)?;
    d.set_item("depth", array(py, f.depth_m.clone(), &[h, w])?)?;
    d.set_item("labels", array(py, f.class_id.clone(), &[h, w])?)?;
    let mask = if out.floor.data.len() == w * h {
        out.floor.data.clone()
    } else {
        vec![0; w * h]
    };
    d.set_item("mask", array(py, mask, &[h, w])?)
}

/// Robot `robot`'s observation and, once its camera has shot, its latest images: what an
/// environment's step returns, in one call (`observation` with `frame`'s arrays).
pub(crate) fn observe<'py>(
    py: Python<'py>,
    env: &Env,
    robot: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let d = observation(py, env, robot)?;
    if let Some(out) = env.session.camera_output(robot) {
        images(py, &d, out)?;
    }
    Ok(d)
}

/// Robot `robot`'s observation (pose, velocity, joints, wrench) as a dict of arrays.
pub(crate) fn observation<'py>(
    py: Python<'py>,
    env: &Env,
    robot: usize,
) -> PyResult<Bound<'py, PyDict>> {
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
pub(crate) fn robots<'py>(py: Python<'py>, env: &Env) -> PyResult<Bound<'py, PyList>> {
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

pub(crate) fn report_json(env: &Env) -> PyResult<Option<String>> {
    env.session
        .report()
        .map(serde_json::to_string)
        .transpose()
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Robot `robot`'s running metrics as a dict (no JSON round trip: the environments read
/// them every step).
pub(crate) fn metrics<'py>(
    py: Python<'py>,
    env: &Env,
    robot: usize,
) -> PyResult<Bound<'py, PyDict>> {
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

pub(crate) fn robot_report_json(env: &Env, robot: usize) -> PyResult<String> {
    let r = env
        .session
        .robot_report(robot)
        .map_err(|e| PyIndexError::new_err(e.to_string()))?;
    serde_json::to_string(&r).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}
