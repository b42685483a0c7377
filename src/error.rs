//! Errors of the roboloop library.

use std::fmt;
use std::path::PathBuf;

/// A problem with a scenario file, located in it.
///
/// Displays as `FILE:LINE:COL: FIELD: MESSAGE`, e.g.
/// `scenes/x.ron:12:5: robots[0].sensors.camera.fov_deg: 190 is out of range [1, 179]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// The scenario file.
    pub file: PathBuf,
    /// 1-based line and column, when known.
    pub line_col: Option<(usize, usize)>,
    /// The field path, when known (`robots[0].camera.fov_deg`).
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some((line, col)) = self.line_col {
            write!(f, ":{line}:{col}")?;
        }
        write!(f, ": ")?;
        if let Some(field) = &self.field {
            write!(f, "{field}: ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for ScenarioError {}

/// Everything the library can fail with.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scenario is malformed or out of range (possibly several problems).
    #[error("{}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n"))]
    Scenario(Vec<ScenarioError>),
    /// Building the world failed.
    #[error(transparent)]
    Sim(#[from] roboloop_sim::SimError),
    /// Reading or writing an output failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The renderer failed (no adapter, device lost, bad camera).
    #[error("rendering: {0}")]
    Render(#[from] roboloop_sim::render::RenderError),
    /// Perception failed (a mask of the wrong size, say).
    #[error("perception: {0}")]
    Perception(#[from] roboloop_perception::PerceptionError),
    /// A segmentation model file could not be read, or does not fit its use.
    #[error("segmentation model {path}: {source}")]
    Model {
        /// The model file.
        path: PathBuf,
        /// The cause.
        source: roboloop_perception::segnet::SegnetError,
    },
    /// A state snapshot could not be written or read back.
    #[error("snapshot: {0}")]
    Snapshot(String),
    /// A feature the scenario asks for that this build cannot run.
    #[error("{0}")]
    Unsupported(String),
    /// An error of the part of a scenario at `field` (a file it names, a robot), found
    /// while compiling it; `engine::model::compile` turns it into a located
    /// [`Error::Scenario`].
    #[error("{field}: {source}")]
    At {
        /// The field path, e.g. `robots[0].perception.path`.
        field: String,
        /// The cause.
        source: Box<Error>,
    },
}

impl Error {
    /// This error, attributed to the scenario field `field` (prefixed to a field it
    /// already names: `robots[1]` then `perception.path`).
    pub fn at(self, field: &str) -> Self {
        match self {
            Error::At {
                field: inner,
                source,
            } => {
                let sep = if inner.starts_with('[') { "" } else { "." };
                Error::At {
                    field: format!("{field}{sep}{inner}"),
                    source,
                }
            }
            other => Error::At {
                field: field.to_string(),
                source: Box::new(other),
            },
        }
    }
}

impl From<ScenarioError> for Error {
    fn from(e: ScenarioError) -> Self {
        Error::Scenario(vec![e])
    }
}
