//! The physical world of roboloop: a rapier3d world, robot models, actuators and sensors.
//!
//! This crate is the only place that speaks rapier's types (glam `Vec3`, `Quat`, `Pose3`);
//! everything it hands out is nalgebra or a plain message type from `roboloop-control`.
//! [`convert`] is the one module that converts between the two.
//!
//! What it does not do: read scenario files (the root package does that and hands over
//! plain specs), plan or control (that is `roboloop-control`), render (that is
//! `roboloop-render`).

pub mod appearance;
pub mod convert;
pub mod error;
pub mod mesh_file;
pub mod robots;
pub mod shapes;
pub mod world;

pub use appearance::{Appearance, SemanticClass, TextureKind};
pub use error::SimError;
pub use robots::diff_drive::{DiffDriveParams, DiffDriveRobot};
pub use shapes::ShapeSpec;
pub use world::{BodyTag, Divergence, Motion, PhysicsSettings, SimWorld, StaticObject};
