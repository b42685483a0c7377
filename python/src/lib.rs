//! `roboloop._native`: the Python package's native module.
//!
//! [`Sim`] wraps one [`roboloop::session::Session`]; [`Batch`] holds several and steps
//! them in parallel (rayon, with the GIL released). The Gymnasium environments in
//! `pysrc/roboloop/` are written in Python on top of these two classes.
//!
//! Frames come out as fresh NumPy arrays: one copy out of the renderer's buffer (which the
//! next frame overwrites), moved into NumPy without a second one.

mod batch;
mod bell;
mod convert;
mod env;
mod sim;

use pyo3::prelude::*;

use batch::Batch;
use sim::Sim;

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Sim>()?;
    m.add_class::<Batch>()?;
    m.add_function(wrap_pyfunction!(bell::bell_store, m)?)?;
    m.add_function(wrap_pyfunction!(bell::bell_load, m)?)?;
    m.add_function(wrap_pyfunction!(bell::bell_wait, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
