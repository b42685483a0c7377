//! Reading a scenario file: RON parsing with located errors, then validation.

use std::path::{Path, PathBuf};

use ron::extensions::Extensions;

use crate::error::{Error, ScenarioError};
use crate::scenario::locate::{Locations, Position};
use crate::scenario::schema::Scenario;
use crate::scenario::validate;

/// The RON dialect of scenario files: `Some(..)` may be left out around optional values
/// and an enum variant's single struct may be written without its extra parentheses
/// (`DiffDrive(wheel_radius_m: 0.05)`).
pub fn ron_options() -> ron::Options {
    ron::Options::default()
        .with_default_extension(Extensions::IMPLICIT_SOME | Extensions::UNWRAP_VARIANT_NEWTYPES)
}

/// Reads, parses and validates a scenario file. Relative asset paths in it are relative to
/// the file's folder.
pub fn load(path: &Path) -> Result<Scenario, Error> {
    let src = std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: path.to_path_buf(),
        line_col: None,
        field: None,
        message: format!("cannot read the scenario file: {e}"),
    })?;
    parse_str(&src, path)
}

/// Parses and validates scenario text; `path` names it in errors and anchors relative
/// asset paths.
pub fn parse_str(src: &str, path: &Path) -> Result<Scenario, Error> {
    let locations = Locations::scan(src);
    let scenario: Scenario = ron_options().from_str(src).map_err(|e| {
        let pos = Position {
            line: e.span.start.line,
            col: e.span.start.col,
        };
        ScenarioError {
            file: path.to_path_buf(),
            line_col: Some((pos.line, pos.col)),
            field: locations.path_at(pos).map(str::to_string),
            message: e.code.to_string(),
        }
    })?;
    let base = asset_base(path);
    let problems = validate::validate(&scenario, &base);
    if problems.is_empty() {
        return Ok(scenario);
    }
    Err(Error::Scenario(
        problems
            .into_iter()
            .map(|p| ScenarioError {
                file: path.to_path_buf(),
                line_col: locations.find(&p.field).map(|p| (p.line, p.col)),
                field: Some(p.field),
                message: p.message,
            })
            .collect(),
    ))
}

/// The folder that relative asset paths of a scenario file start from.
pub fn asset_base(scenario_path: &Path) -> PathBuf {
    scenario_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}
