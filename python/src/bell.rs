//! Handshakes between processes through shared memory, for the processes vector
//! environment (`pysrc/roboloop/vector.py`).
//!
//! The slots are the `int64` entries of a NumPy array over memory that both processes map
//! (a `multiprocessing.RawArray`). Each is read and written as one sequentially
//! consistent atomic: a step's observations, written before its "done" slot, are seen
//! by the other process once it sees that slot, on every architecture (NumPy's own
//! stores promise no such order), and a process that announces it is going to sleep and
//! then looks at a slot, against one that writes the slot and then looks at the
//! announcement, cannot both miss each other. A round trip through a slot takes about
//! a microsecond where one through a pipe takes about 35 (measured on a 2-core virtual
//! machine), a tenth of the step of a small world.

use std::sync::atomic::{AtomicI64, Ordering};
use std::time::{Duration, Instant};

use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;

/// Slot `index` of `slots` as an atomic, after checking the array.
fn slot<'a>(slots: &'a Bound<'_, PyArray1<i64>>, index: usize) -> PyResult<&'a AtomicI64> {
    if !slots.is_contiguous() {
        return Err(PyValueError::new_err(
            "the bell slots must be a contiguous int64 array",
        ));
    }
    if index >= slots.len() {
        return Err(PyIndexError::new_err(format!(
            "bell slot {index} of an array of {}",
            slots.len()
        )));
    }
    // SAFETY: `index` is in bounds of a contiguous array of i64 that `slots` keeps alive
    // for 'a; the pointer is aligned for i64 (NumPy aligns an int64 array's data, and
    // `AtomicI64` has i64's alignment on the 64-bit targets this package builds for,
    // checked below). Every access to these slots, from either process, goes through
    // this module's atomics.
    let ptr = unsafe { slots.data().add(index) };
    if !(ptr as usize).is_multiple_of(std::mem::align_of::<AtomicI64>()) {
        return Err(PyValueError::new_err(
            "the bell slots are not aligned for 64-bit atomics",
        ));
    }
    // SAFETY: aligned and valid for 'a (above); shared only through atomic operations.
    Ok(unsafe { AtomicI64::from_ptr(ptr) })
}

/// Writes `value` into slot `index`.
#[pyfunction]
pub fn bell_store(slots: &Bound<'_, PyArray1<i64>>, index: usize, value: i64) -> PyResult<()> {
    slot(slots, index)?.store(value, Ordering::SeqCst);
    Ok(())
}

/// Slot `index`'s value.
#[pyfunction]
pub fn bell_load(slots: &Bound<'_, PyArray1<i64>>, index: usize) -> PyResult<i64> {
    Ok(slot(slots, index)?.load(Ordering::SeqCst))
}

/// Spins, with the GIL released, until slot `index` holds `target` or `-target`, for at
/// most `seconds`; returns the slot's value then (the caller compares it).
#[pyfunction]
pub fn bell_wait(
    py: Python<'_>,
    slots: &Bound<'_, PyArray1<i64>>,
    index: usize,
    target: i64,
    seconds: f64,
) -> PyResult<i64> {
    if !seconds.is_finite() || seconds < 0.0 {
        return Err(PyValueError::new_err(format!("a bell wait of {seconds} s")));
    }
    let cell = slot(slots, index)?;
    let reached = |v: i64| v == target || v == target.wrapping_neg();
    let value = cell.load(Ordering::SeqCst);
    if reached(value) || seconds == 0.0 {
        return Ok(value);
    }
    let limit = Duration::from_secs_f64(seconds);
    Ok(py.detach(|| {
        let start = Instant::now();
        loop {
            // Look at the clock once every 64 looks at the slot.
            for _ in 0..64 {
                let v = cell.load(Ordering::SeqCst);
                if reached(v) {
                    return v;
                }
                std::hint::spin_loop();
            }
            if start.elapsed() >= limit {
                return cell.load(Ordering::SeqCst);
            }
        }
    }))
}
