//! Limits that hold for every scenario: every number finite and of a sane magnitude, the
//! physics step within its range, a run's steps and trace rows bounded.

use super::{Checker, num};
use crate::scenario::schema::Scenario;

/// The shortest physics step, seconds (a 100 kHz physics rate). Rigid-body contact needs
/// nothing finer, a one-second run is then at most 10^5 steps, and stage rates stay exact
/// integer divisors in f64 (see [`Checker::rate`]). Much shorter steps made rates that do
/// not divide the physics rate pass and made runs that never end.
pub const MIN_DT_SECS: f64 = 1e-5;
/// The longest physics step, seconds.
pub const MAX_DT_SECS: f64 = 0.1;
/// The most physics steps one run takes (28 simulated hours at 1 kHz).
pub const MAX_STEPS: f64 = 1e8;
/// The most rows one `trace.csv` holds (at about 300 bytes a row, under 1 GB): the trace
/// is streamed to disk, so its length is bounded by the scenario, not by memory.
pub const MAX_TRACE_ROWS: f64 = 2e6;
/// The smallest non-zero magnitude of any number in a scenario: the smallest physical
/// constant in the shipped scenes is 1.2e-7 (a rotor's torque coefficient), and values
/// far below it turn into zero in f32 (a field of view of 1e-300 degrees did).
pub const MIN_MAGNITUDE: f64 = 1e-15;
/// The largest magnitude of any number in a scenario.
pub const MAX_MAGNITUDE: f64 = 1e9;
/// The largest magnitude of a length or coordinate (a field whose name ends in `_m`),
/// metres. rapier works in f32, whose resolution at 10^5 m is 8 mm; beyond that contact
/// and collision break down (a wall at 2^64 m made parry panic).
pub const MAX_LENGTH_M: f64 = 1e5;

/// Every number of the scenario (defaults and `--set` values included) is finite and of a
/// sane magnitude. The scenario is written as RON and its number tokens read back with
/// their field paths, so no field can be forgotten.
pub(super) fn check_numbers(c: &mut Checker, s: &Scenario) {
    let Ok(text) = ron::to_string(s) else {
        c.fail("", "the scenario cannot be written back as RON".into());
        return;
    };
    for (path, token) in crate::scenario::locate::Locations::scan(&text).numbers() {
        let Ok(v) = token.replace('_', "").parse::<f64>() else {
            continue; // not a decimal number (a hexadecimal integer, say)
        };
        let integer = !token.contains(['.', 'e', 'E', 'N', 'n']);
        if !v.is_finite() {
            c.fail(&path, format!("{token} is not a finite number"));
        } else if integer {
            continue; // counts and seeds: their types bound them
        } else if v != 0.0 && v.abs() < MIN_MAGNITUDE {
            c.fail(
                &path,
                format!(
                    "{} is too small to be meant (below {MIN_MAGNITUDE:e}; write 0 for zero)",
                    num(v)
                ),
            );
        } else if is_length(&path) && v.abs() > MAX_LENGTH_M {
            c.fail(
                &path,
                format!(
                    "{} m is beyond the {} m that f32 physics resolves",
                    num(v),
                    num(MAX_LENGTH_M)
                ),
            );
        } else if v.abs() > MAX_MAGNITUDE {
            c.fail(
                &path,
                format!(
                    "{} is too large (magnitude at most {MAX_MAGNITUDE:e})",
                    num(v)
                ),
            );
        }
    }
}

/// Whether the field at `path` is a length (its name ends in `_m`).
fn is_length(path: &str) -> bool {
    let name = path.rsplit('.').next().unwrap_or(path);
    let name = name.split('[').next().unwrap_or(name);
    name.ends_with("_m")
}

/// A run's number of steps and trace rows are bounded.
pub(super) fn check_length(c: &mut Checker, s: &Scenario) {
    let (dt, duration) = (s.physics.dt_secs, s.duration_secs);
    if !(dt > 0.0 && duration > 0.0 && dt.is_finite() && duration.is_finite()) {
        return; // already reported
    }
    let steps = duration / dt;
    if steps > MAX_STEPS {
        c.fail(
            "duration_secs",
            format!(
                "{} s at {} s a step is {steps:.3e} steps; a run is at most {MAX_STEPS:e} \
                 steps (split it, or use a longer physics.dt_secs)",
                num(duration),
                num(dt)
            ),
        );
    }
    let rows = duration * s.output.trace_rate_hz;
    if rows.is_finite() && rows > MAX_TRACE_ROWS {
        c.fail(
            "output.trace_rate_hz",
            format!(
                "{} s at {} Hz is {rows:.3e} trace rows; a trace is at most \
                 {MAX_TRACE_ROWS:e} rows (lower the trace rate)",
                num(duration),
                num(s.output.trace_rate_hz)
            ),
        );
    }
}
