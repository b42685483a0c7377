//! Errors of the sim crate.

use std::path::PathBuf;

/// Everything that can go wrong while building or loading a world.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A mesh file could not be read or parsed.
    #[error("cannot load mesh '{path}': {message}")]
    Mesh {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A shape that rapier cannot build (for example a degenerate convex hull).
    #[error("invalid shape: {0}")]
    Shape(String),
    /// A snapshot could not be written or read back.
    #[error("snapshot: {0}")]
    Snapshot(String),
}
