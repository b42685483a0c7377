//! roboloop: a closed-loop robotics simulator.
//!
//! This package wires the workspace together. Its folders follow the loop:
//!
//! - [`scenario`]: the RON schema, loading with located errors, validation;
//! - [`engine`]: the compiled [`Model`], the mutable [`engine::state::RunState`], the
//!   sensor rig and the tick;
//! - [`robots`]: the robot kinds (rover, quadrotor, arm), each behind the
//!   [`robots::Robot`] trait;
//! - [`outputs`]: `report.json`, `trace.csv` and MCAP recordings;
//! - [`run`]: one run from t = 0 to its end, writing the outputs;
//! - [`session`]: a run advanced by the caller, who supplies masks and commands
//!   (`perception: External`, `controller: External`; the Python package's face);
//! - [`tools`]: batches and sweeps, datasets and training, benchmarks, the camera study,
//!   frame rendering and figures.
//!
//! Data flows one way each tick: sense -> perceive -> plan -> control -> actuate ->
//! physics step -> evaluate (see [`engine::tick`]). Dependencies point one way too:
//! `tools -> run -> outputs -> engine -> robots -> scenario`.

pub mod engine;
pub mod error;
pub mod outputs;
pub mod rng;
pub mod robots;
pub mod run;
pub mod scenario;
pub mod session;
pub mod tools;

pub use engine::model::Model;
pub use engine::tick::Outcome;
pub use error::{Error, ScenarioError};
pub use outputs::report::Report;
pub use run::{prepare, run_to_dir, run_to_dir_with, simulate};
