//! The segmentation model's error type.
//!
//! [`SegnetError`] says exactly what went wrong: which tensor had which shape against which
//! expected shape, which metadata key was missing, which file could not be read. It wraps
//! the crate's [`PerceptionError`] (mask sizes, etc.) rather than repeating it.

use std::path::PathBuf;

use thiserror::Error;

use crate::error::PerceptionError;

/// Everything that can go wrong while building, training, saving, loading or running a
/// segmentation network.
#[derive(Debug, Error)]
pub enum SegnetError {
    /// A configuration value is out of range.
    #[error("bad configuration: {0}")]
    Config(String),
    /// The dataset is unusable (empty, mixed sizes, wrong buffer lengths...).
    #[error("dataset: {0}")]
    Dataset(String),
    /// An image or mask did not have the size the model or engine expects.
    #[error("{what}: expected {expected_width}x{expected_height}, got {width}x{height}")]
    FrameSize {
        /// Which input.
        what: &'static str,
        /// Expected width in pixels.
        expected_width: u32,
        /// Expected height in pixels.
        expected_height: u32,
        /// Width supplied.
        width: u32,
        /// Height supplied.
        height: u32,
    },
    /// Training produced a non-finite loss (diverged).
    #[error("diverged: loss is {loss} at epoch {epoch}, step {step}")]
    Diverged {
        /// Epoch (0-based).
        epoch: usize,
        /// Step within the epoch (0-based).
        step: usize,
        /// The loss value seen.
        loss: f32,
    },
    /// The safetensors container itself could not be parsed or written.
    #[error("safetensors: {0}")]
    Safetensors(#[from] safetensors::SafeTensorError),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A required metadata key is absent from a model file.
    #[error("model file: metadata key '{key}' is missing")]
    MissingMetadata {
        /// The key.
        key: &'static str,
    },
    /// A metadata value could not be parsed.
    #[error("model file: metadata '{key}' = '{value}' is not valid")]
    BadMetadata {
        /// The key.
        key: &'static str,
        /// The value found.
        value: String,
    },
    /// The file's format version is not the one this code reads.
    #[error("model file: format version {found}, this build reads version {expected}")]
    Version {
        /// Version this code reads.
        expected: u32,
        /// Version in the file.
        found: String,
    },
    /// The file holds a different architecture or width than requested.
    #[error("model file: {field} is '{found}', expected '{expected}'")]
    ArchitectureMismatch {
        /// Which field (`arch`, `width`, `binary_encoder`, `kind`).
        field: &'static str,
        /// What the caller expected.
        expected: String,
        /// What the file says.
        found: String,
    },
    /// A tensor the architecture needs is absent from the file.
    #[error("model file: tensor '{name}' is missing")]
    MissingTensor {
        /// Tensor name.
        name: String,
    },
    /// A tensor holds NaN or infinite values (a diverged or corrupted model).
    #[error("model file: tensor '{name}' has {count} values that are not finite")]
    NonFinite {
        /// Tensor name.
        name: String,
        /// How many of its values are NaN or infinite.
        count: usize,
    },
    /// The file holds a tensor the architecture does not have.
    #[error("model file: unexpected tensor '{name}'")]
    UnexpectedTensor {
        /// Tensor name.
        name: String,
    },
    /// A tensor has the wrong shape.
    #[error("model file: tensor '{name}' has shape {found:?}, expected {expected:?}")]
    ShapeMismatch {
        /// Tensor name.
        name: String,
        /// Shape the architecture needs.
        expected: Vec<usize>,
        /// Shape in the file.
        found: Vec<usize>,
    },
    /// A tensor has a dtype other than F32.
    #[error("model file: tensor '{name}' has dtype {found}, expected F32")]
    Dtype {
        /// Tensor name.
        name: String,
        /// Dtype in the file.
        found: String,
    },
    /// The engine cannot run this architecture.
    #[error("engine: {0}")]
    Engine(String),
    /// An error from the rest of the crate (mask sizes...).
    #[error(transparent)]
    Perception(#[from] PerceptionError),
}

/// Result alias for the segmentation model.
pub type Result<T> = std::result::Result<T, SegnetError>;
