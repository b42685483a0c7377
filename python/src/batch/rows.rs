//! A batch's observations as stacked rows, filled in parallel.

use numpy::PyUntypedArrayMethods;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

use crate::env::Env;

/// The sizes of a batch's observation rows.
pub(crate) struct Dims {
    pub(crate) n: usize,
    pub(crate) joints: usize,
    pub(crate) w: usize,
    pub(crate) h: usize,
    pub(crate) camera: bool,
}

impl Dims {
    /// Rows of at least one element, so that every zipped iterator has `n` rows.
    pub(crate) fn row_joints(&self) -> usize {
        self.joints.max(1)
    }
    pub(crate) fn row_px(&self) -> usize {
        (self.w * self.h).max(1)
    }
}

/// Owned observation buffers for every environment of a batch.
pub(crate) struct Buffers {
    pub(crate) pose: Vec<f64>,
    pub(crate) velocity: Vec<f64>,
    pub(crate) joints: Vec<f64>,
    pub(crate) wrench: Vec<f64>,
    pub(crate) color: Vec<u8>,
    pub(crate) depth: Vec<f32>,
    pub(crate) labels: Vec<u8>,
    pub(crate) mask: Vec<u8>,
}

impl Buffers {
    pub(crate) fn zeros(d: &Dims) -> Self {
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

    pub(crate) fn rows(&mut self) -> Rows<'_> {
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
pub(crate) struct Rows<'a> {
    pub(crate) pose: &'a mut [f64],
    pub(crate) velocity: &'a mut [f64],
    pub(crate) joints: &'a mut [f64],
    pub(crate) wrench: &'a mut [f64],
    pub(crate) color: &'a mut [u8],
    pub(crate) depth: &'a mut [f32],
    pub(crate) labels: &'a mut [u8],
    pub(crate) mask: &'a mut [u8],
}

/// One environment and its rows, as [`fill_rows`] zips them.
pub(crate) type Row<'a> = (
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
pub(crate) fn fill_rows(envs: &mut [Env], robot: usize, d: &Dims, r: Rows<'_>) {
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
        f.color_rgb_into(color);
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
pub(crate) fn pick<'a, T: numpy::Element>(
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
pub(crate) fn writable<'py, T: numpy::Element>(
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
