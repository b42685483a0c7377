//! Scenario files: the RON schema, loading with located errors, and validation.
//!
//! A scenario file describes a whole run. [`load`] reads it, deserializes it into an
//! immutable [`Scenario`] and validates every number; any problem comes back as one
//! [`ScenarioError`](crate::error::ScenarioError) naming the file, line:column and field.
//! Defaults live in the `Default` impls of the schema types (see `docs/scenario.md`).

pub mod arm;
pub mod generate;
pub mod load;
pub mod locate;
pub mod overrides;
pub mod schema;
pub mod validate;

pub use arm::{ArmTaskSpec, ScanSpec};
pub use load::{load, parse_str};
pub use schema::*;
