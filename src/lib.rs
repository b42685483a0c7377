//! roboloop: a closed-loop robotics simulator.
//!
//! This package wires the workspace together: the scenario schema ([`scenario`]), its
//! compilation into an immutable [`model::Model`], the mutable [`state::RunState`], the
//! tick ([`tick`]), and the outputs ([`report`], [`trace`]). The binary adds the CLI.
//!
//! Data flows one way each tick: sense -> perceive -> plan -> control -> actuate ->
//! physics step (see [`tick`]).

pub mod arm;
pub mod batch;
pub mod bench;
pub mod camera_study;
pub mod dataset;
pub mod error;
pub mod learn;
pub mod model;
pub mod navigation;
pub mod optimal;
pub mod plot;
pub mod quadrotor;
pub mod record;
pub mod render_frames;
pub mod report;
pub mod rig;
pub mod rng;
pub mod run;
pub mod scenario;
pub mod segmentation;
pub mod state;
pub mod tick;
pub mod trace;

pub use error::{Error, ScenarioError};
pub use model::Model;
pub use report::Report;
pub use run::{prepare, run_to_dir, simulate};
pub use tick::Outcome;
