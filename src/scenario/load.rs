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
        .with_recursion_limit(2 * MAX_NESTING)
}

/// The largest scenario file read, bytes. The shipped scenes are under 20 KB and a
/// generated world's RON under 100 KB; a bound keeps a wrong file (a log, a dataset)
/// from being read whole.
pub const MAX_FILE_BYTES: u64 = 4 << 20;

pub use crate::scenario::locate::MAX_NESTING;

/// Reads, parses and validates a scenario file. Relative asset paths in it are relative to
/// the file's folder.
pub fn load(path: &Path) -> Result<Scenario, Error> {
    let unreadable = |message: String| ScenarioError {
        file: path.to_path_buf(),
        line_col: None,
        field: None,
        message,
    };
    let size = std::fs::metadata(path)
        .map_err(|e| unreadable(format!("cannot read the scenario file: {e}")))?
        .len();
    if size > MAX_FILE_BYTES {
        return Err(unreadable(format!(
            "the file is {size} bytes; a scenario is at most {MAX_FILE_BYTES} bytes"
        ))
        .into());
    }
    let src = std::fs::read_to_string(path)
        .map_err(|e| unreadable(format!("cannot read the scenario file: {e}")))?;
    parse_str(&src, path)
}

/// Parses and validates scenario text; `path` names it in errors and anchors relative
/// asset paths.
pub fn parse_str(src: &str, path: &Path) -> Result<Scenario, Error> {
    let locations = Locations::scan(src);
    if let Some(pos) = locations.too_deep() {
        return Err(ScenarioError {
            file: path.to_path_buf(),
            line_col: Some((pos.line, pos.col)),
            field: None,
            message: format!("nested more than {MAX_NESTING} levels deep"),
        }
        .into());
    }
    let scenario: Scenario = ron_options().from_str(src).map_err(|e| {
        let pos = Position {
            line: e.span.start.line,
            col: e.span.start.col,
        };
        ScenarioError {
            file: path.to_path_buf(),
            line_col: Some((pos.line, pos.col)),
            field: syntax_field(&e.code, locations.path_at(pos)),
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

/// The field a parse error is about: the innermost field around it, and for an unknown,
/// missing or repeated field, that field's own path.
fn syntax_field(code: &ron::Error, around: Option<&str>) -> Option<String> {
    let name = match code {
        ron::Error::NoSuchStructField { found, .. } => found.as_str(),
        ron::Error::MissingStructField { field, .. }
        | ron::Error::DuplicateStructField { field, .. } => field,
        _ => return around.map(str::to_string),
    };
    Some(match around {
        Some(p) if p == name || p.ends_with(&format!(".{name}")) => p.to_string(),
        Some(p) => format!("{p}.{name}"),
        None => name.to_string(),
    })
}

/// A problem with `field` of the scenario file `path`, located at the line that writes
/// it (or its nearest written ancestor).
pub fn located(path: &Path, field: String, message: String) -> ScenarioError {
    let line_col = std::fs::read_to_string(path)
        .ok()
        .and_then(|src| Locations::scan(&src).find(&field))
        .map(|p| (p.line, p.col));
    ScenarioError {
        file: path.to_path_buf(),
        line_col,
        field: Some(field),
        message,
    }
}

/// The folder that relative asset paths of a scenario file start from.
pub fn asset_base(scenario_path: &Path) -> PathBuf {
    scenario_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}
