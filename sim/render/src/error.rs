//! The crate's one error type.
//!
//! Every fallible call in `roboloop-render` returns [`RenderError`]; messages name what went
//! wrong and, where it helps, what to install or change. Nothing in the crate panics on bad
//! input: invalid cameras, meshes or non-finite poses come back as errors.

use std::path::PathBuf;

use crate::scene::MeshId;

/// Everything that can go wrong while setting up the GPU, rendering or writing images.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter was found for the requested backend.
    #[error("no GPU adapter for backend {backend}: {hint} (wgpu said: {reason})")]
    NoAdapter {
        /// The backend that was asked for, as text (`gl`, `vulkan`, `auto`, ...).
        backend: String,
        /// What to install or set to make one appear.
        hint: String,
        /// wgpu's own reason.
        reason: String,
    },
    /// The adapter refused to create a device with the limits the renderer needs.
    #[error("adapter '{adapter}' could not create a device")]
    RequestDevice {
        /// Adapter name.
        adapter: String,
        /// wgpu's error.
        #[source]
        source: wgpu::RequestDeviceError,
    },
    /// A backend name given on a command line was not recognised.
    #[error("unknown render backend '{0}': expected auto, gl, vulkan, metal or dx12")]
    UnknownBackend(String),
    /// A camera specification is unusable (zero size, bad field of view, near >= far, ...).
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// A mesh is malformed (index out of range, normals and positions differ in length, ...).
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    /// An instance refers to a mesh that was never added to this renderer.
    #[error("instance {instance} uses mesh {mesh:?}, which this renderer does not know")]
    UnknownMesh {
        /// Index of the instance in `RenderScene::instances`.
        instance: usize,
        /// The unknown id.
        mesh: MeshId,
    },
    /// A pose, scale, colour or light holds NaN or infinity.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// A scene value is out of range (texture scale <= 0, zero light direction, ...).
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    /// More directional lights than the shader supports.
    #[error("{count} directional lights given; the renderer supports at most {max}")]
    TooManyLights {
        /// Lights given.
        count: usize,
        /// [`crate::MAX_LIGHTS`].
        max: usize,
    },
    /// wgpu reported a validation, out-of-memory or internal error.
    #[error("GPU error: {0}")]
    Gpu(String),
    /// Reading the rendered targets back to the CPU failed.
    #[error("reading the frame back from the GPU failed: {0}")]
    Readback(String),
    /// Encoding or writing a PNG failed.
    #[error("writing PNG '{path}'")]
    Png {
        /// The file that was being written.
        path: PathBuf,
        /// The `image` crate's error.
        #[source]
        source: image::ImageError,
    },
    /// A frame's buffers do not match its width and height (e.g. built by hand).
    #[error("frame buffers do not match {width}x{height}: {what}")]
    FrameSize {
        /// Frame width in pixels.
        width: u32,
        /// Frame height in pixels.
        height: u32,
        /// Which buffer is wrong.
        what: String,
    },
}
