//! `--set PATH=VALUE`: one field of a scenario changed from the command line, then the
//! scenario validated again. Every command that takes a scenario accepts it; a batch's
//! `--set PATH=V1,V2` sweeps are grids of such assignments.
//!
//! `PATH` is the field's path as error messages name it (`robots[0].sensors.camera.
//! tilt_down_deg`); enum wrappers are descended transparently. `VALUE` is JSON where it
//! parses as an object or array, else `true`/`false`, `null` (clears an optional field),
//! an integer, a number, or a string (an enum variant's name).

use std::path::Path;

use crate::error::{Error, ScenarioError};
use crate::scenario::{Scenario, validate};

/// One `PATH=VALUE` assignment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Assignment {
    /// The field's path.
    pub path: String,
    /// The value, as written.
    pub value: String,
}

impl std::str::FromStr for Assignment {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (path, value) = s
            .split_once('=')
            .ok_or_else(|| format!("'{s}' is not PATH=VALUE"))?;
        let (path, value) = (path.trim(), value.trim());
        if path.is_empty() || value.is_empty() {
            return Err(format!("'{s}' is not PATH=VALUE"));
        }
        Ok(Self {
            path: path.to_string(),
            value: value.to_string(),
        })
    }
}

/// `assignments` as the `(path, value)` pairs [`apply`] takes.
pub fn pairs(assignments: &[Assignment]) -> Vec<(String, String)> {
    assignments
        .iter()
        .map(|a| (a.path.clone(), a.value.clone()))
        .collect()
}

/// The scenario with each `path=value` assignment applied, validated again.
pub fn apply(
    base: &Scenario,
    assignments: &[(String, String)],
    file: &Path,
) -> Result<Scenario, Error> {
    if assignments.is_empty() {
        return Ok(base.clone());
    }
    // Located at the field's line in the file (or its nearest written parent).
    let located = |field: &str, message: String| -> ScenarioError {
        crate::scenario::load::located(file, field.to_string(), message)
    };
    let mut value = serde_json::to_value(base).map_err(|e| located("", e.to_string()))?;
    for (path, raw) in assignments {
        let slot = find_mut(&mut value, path)
            .ok_or_else(|| located(path, "--set: no such field".into()))?;
        *slot = parse_value(raw);
    }
    let scenario: Scenario =
        serde_json::from_value(value).map_err(|e| located("--set", e.to_string()))?;
    let problems = validate::validate(&scenario, &crate::scenario::load::asset_base(file));
    if let Some(p) = problems.into_iter().next() {
        return Err(located(&p.field, format!("{} (set by --set)", p.message)).into());
    }
    Ok(scenario)
}

fn parse_value(raw: &str) -> serde_json::Value {
    // JSON objects and arrays, e.g. {"Model":{"path":"../assets/models/x.safetensors"}}.
    if raw.starts_with(['{', '['])
        && let Ok(v) = serde_json::from_str(raw)
    {
        return v;
    }
    if let Ok(b) = raw.parse::<bool>() {
        return serde_json::Value::Bool(b);
    }
    // `null` clears an optional field, e.g. robots[0].kind.scan.hole_slide=null.
    if raw == "null" {
        return serde_json::Value::Null;
    }
    if let Ok(i) = raw.parse::<i64>() {
        return serde_json::Value::from(i);
    }
    if let Ok(f) = raw.parse::<f64>() {
        return serde_json::Value::from(f);
    }
    serde_json::Value::String(raw.to_string())
}

/// The value at a dotted path with `[i]` indices. Enum wrappers (objects with one key that
/// is not the next segment) are descended transparently, as in error messages.
fn find_mut<'a>(mut v: &'a mut serde_json::Value, path: &str) -> Option<&'a mut serde_json::Value> {
    for segment in path.split('.') {
        let (name, indices) = match segment.find('[') {
            Some(i) => (&segment[..i], &segment[i..]),
            None => (segment, ""),
        };
        if !name.is_empty() {
            v = field_mut(v, name)?;
        }
        for index in indices.split('[').filter(|s| !s.is_empty()) {
            let i: usize = index.trim_end_matches(']').parse().ok()?;
            v = v.get_mut(i)?;
        }
    }
    Some(v)
}

fn field_mut<'a>(v: &'a mut serde_json::Value, name: &str) -> Option<&'a mut serde_json::Value> {
    let obj = v.as_object_mut()?;
    if obj.contains_key(name) {
        return obj.get_mut(name);
    }
    if obj.len() == 1 {
        let inner = obj.values_mut().next()?;
        return field_mut(inner, name);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::{Assignment, parse_value};
    use serde_json::{Value, json};

    #[test]
    fn assignments_split_at_the_first_equals_sign() {
        let a: Assignment = "robots[0].perception={\"Model\":{\"path\":\"a=b\"}}"
            .parse()
            .expect("parses");
        assert_eq!(a.path, "robots[0].perception");
        assert_eq!(a.value, "{\"Model\":{\"path\":\"a=b\"}}");
        assert!("no_equals".parse::<Assignment>().is_err());
        assert!("=3".parse::<Assignment>().is_err());
    }

    #[test]
    fn set_values_parse_as_json_bools_numbers_null_or_strings() {
        assert_eq!(parse_value("null"), Value::Null);
        assert_eq!(parse_value("false"), Value::Bool(false));
        assert_eq!(parse_value("3"), json!(3));
        assert_eq!(parse_value("0.25"), json!(0.25));
        assert_eq!(parse_value("GroundTruth"), json!("GroundTruth"));
        assert_eq!(
            parse_value(r#"{"Model":{"path":"m"}}"#),
            json!({"Model": {"path": "m"}})
        );
    }
}
