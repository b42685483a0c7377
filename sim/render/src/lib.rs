//! Offscreen wgpu renderer for roboloop's simulated cameras.
//!
//! One call to [`Renderer::render`] draws a [`RenderScene`] from a [`CameraSpec`] into a
//! caller-owned [`Frame`]: 8-bit colour, per-pixel class and instance ids, and metric
//! z-depth, all from a single render pass (labels match colour pixel for pixel). The
//! projection is built from the OpenCV intrinsics K ([`Intrinsics`]), so a world point lands
//! where `K * camera_from_world * X` predicts. Materials are procedural ([`Texture`]), so
//! nothing is downloaded and output bytes are repeatable on one backend and driver.
//! [`apply_sensor_effects`] adds blur, exposure and noise on the CPU; [`png`] writes images.
//!
//! It runs without a GPU: wgpu's GL backend on Mesa llvmpipe (through EGL) needs nothing
//! installed. It does not do shadows, transparency, anti-aliasing, lens distortion or
//! windows; it knows nothing about physics (callers pass poses in).
//!
//! Frames: world is Z-up, metres, radians; the camera frame is OpenCV (+z forward, +x right,
//! +y down); poses read `world_from_camera`, `world_from_mesh`.

mod bench_scene;
mod camera;
mod cull;
mod device;
mod effects;
mod error;
mod frame;
mod mesh;
mod pipeline;
pub mod png;
mod renderer;
mod scene;
mod targets;

pub use bench_scene::{BENCH_BOXES, BenchScene};
pub use camera::{CameraSpec, Intrinsics, look_at};
pub use device::{AdapterSummary, BackendChoice};
pub use effects::{SensorEffects, apply_sensor_effects};
pub use error::RenderError;
pub use frame::Frame;
pub use mesh::Mesh;
pub use pipeline::SCENE_WGSL;
pub use renderer::Renderer;
pub use scene::{
    DirectionalLight, Instance, Lighting, MAX_LIGHTS, Material, MeshId, RenderScene, Texture,
};
