//! The loop itself: the compiled [`model::Model`] (immutable), the [`state::RunState`]
//! (snapshotted), the [`rig::SensorRig`] (renderer and per-robot scratch, rebuilt), and
//! [`tick::tick`], which advances them by one physics step.

pub mod calibration;
pub mod model;
pub mod rig;
pub mod state;
pub mod tick;
