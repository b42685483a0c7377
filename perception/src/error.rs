//! The crate's one error type.
//!
//! Every fallible function in `roboloop-perception` returns [`PerceptionError`]. Variants
//! carry enough context (which buffer, which sizes, which corner) to print a useful message
//! without the caller re-describing the call.

use thiserror::Error;

/// Everything that can go wrong in perception.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PerceptionError {
    /// A buffer does not have the length its stated dimensions imply.
    #[error("{what}: {width}x{height} needs {expected} elements, got {actual}")]
    BufferSize {
        /// Which buffer (e.g. `"class-id image"`).
        what: String,
        /// Stated width in pixels.
        width: u32,
        /// Stated height in pixels.
        height: u32,
        /// Length the dimensions imply.
        expected: usize,
        /// Length actually supplied.
        actual: usize,
    },
    /// Two inputs that must agree in size do not.
    #[error("{what}: {left_width}x{left_height} vs {right_width}x{right_height}")]
    SizeMismatch {
        /// What was being compared (e.g. `"predicted vs truth mask"`).
        what: String,
        /// Width of the first input.
        left_width: u32,
        /// Height of the first input.
        left_height: u32,
        /// Width of the second input.
        right_width: u32,
        /// Height of the second input.
        right_height: u32,
    },
    /// A mask buffer holds a value other than 0 or 1.
    #[error("mask value {value} at index {index} is neither 0 nor 1")]
    MaskValue {
        /// Index of the offending element.
        index: usize,
        /// The value found there.
        value: u8,
    },
    /// Fewer point correspondences than an estimator needs, or mismatched lists.
    #[error("homography estimation: {got} correspondences given ({detail}), need at least {need}")]
    TooFewCorrespondences {
        /// Number supplied.
        got: usize,
        /// Number required.
        need: usize,
        /// Extra detail (e.g. mismatched list lengths).
        detail: String,
    },
    /// The input is geometrically degenerate (collinear points, singular matrix...).
    #[error("degenerate geometry: {0}")]
    Degenerate(String),
    /// A NaN or infinity where a finite number is required.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// A parameter is outside its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// A checkerboard corner could not be located near its predicted position.
    #[error("checkerboard corner {index} near pixel ({u:.1}, {v:.1}): {reason}")]
    CornerNotFound {
        /// Row-major index of the inner corner on the board.
        index: usize,
        /// Predicted pixel column.
        u: f64,
        /// Predicted pixel row.
        v: f64,
        /// Why refinement failed.
        reason: String,
    },
}

/// Shorthand for results in this crate.
pub type Result<T> = std::result::Result<T, PerceptionError>;

/// Checks that a `len`-element buffer matches `width x height x channels`.
pub(crate) fn check_len(
    what: &str,
    width: u32,
    height: u32,
    channels: usize,
    actual: usize,
) -> Result<()> {
    let expected = width as usize * height as usize * channels;
    if expected == actual {
        Ok(())
    } else {
        Err(PerceptionError::BufferSize {
            what: what.to_owned(),
            width,
            height,
            expected,
            actual,
        })
    }
}
