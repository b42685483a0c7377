//! The physical world of roboloop: a rapier3d world, robot models, actuators and sensors.
//!
//! This crate is the only place that speaks rapier's types (glam `Vec3`, `Quat`, `Pose3`);
//! everything it hands out is nalgebra or a plain message type from `roboloop-control`.
//! [`convert`] is the one module that converts between the two.
//!
//! [`scene_view`] turns the world into the renderer's scene; the renderer itself is the
//! sibling crate `roboloop-render` (in `sim/render/`), re-exported here as [`render`].
//!
//! What it does not do: read scenario files (the root package does that and hands over
//! plain specs), or plan and control (that is `roboloop-control`).

pub mod appearance;
pub mod convert;
pub mod error;
pub mod mesh_file;
pub mod road;
pub mod robots;
pub mod scene_view;
pub mod shapes;
pub mod workpiece;
pub mod world;

pub use appearance::{Appearance, SemanticClass, TextureKind};
pub use error::SimError;
pub use road::{Centreline, CentrelineProjection, RoadSpec, RoadWorld};
pub use roboloop_render as render;
pub use robots::diff_drive::{DiffDriveParams, DiffDriveRobot};
pub use robots::panda::{Panda, PandaParams, Wrench};
pub use robots::quadrotor::{MotorState, Quadrotor, QuadrotorParams};
pub use scene_view::{LightSpec, SceneView};
pub use shapes::ShapeSpec;
pub use workpiece::{SurfaceSamples, Workpiece, WorkpieceSpec};
pub use world::{
    BodyTag, ClearanceProbe, Divergence, Motion, PhysicsSettings, SimWorld, StaticObject,
};
