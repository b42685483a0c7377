//! Range and consistency checks of a deserialized scenario.
//!
//! Each problem names the field path that `locate` turns into a line and column. All
//! problems are collected, not just the first.
//!
//! - [`limits`]: every number finite and of a sane size, the run's length bounded;
//! - [`world`]: ground, road, walls, obstacles, lights, randomisation;
//! - [`robots`]: each robot's body, sensors, controller and task.

mod limits;
mod robots;
mod world;

use std::collections::BTreeSet;
use std::path::Path;

use roboloop_sim::Appearance;

use crate::scenario::schema::*;

pub use limits::{
    MAX_DT_SECS, MAX_LENGTH_M, MAX_MAGNITUDE, MAX_STEPS, MAX_TRACE_ROWS, MIN_DT_SECS, MIN_MAGNITUDE,
};

/// One problem: the field and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Field path, e.g. `robots[0].sensors.camera.fov_deg`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// Every problem of `scenario`; `base` is the folder relative asset paths start from.
pub fn validate(scenario: &Scenario, base: &Path) -> Vec<Problem> {
    let mut c = Checker {
        problems: Vec::new(),
        physics_rate_hz: 0.0,
    };
    let s = scenario;
    if s.schema_version != SCHEMA_VERSION {
        c.fail(
            "schema_version",
            format!(
                "{} is not supported (this build reads {SCHEMA_VERSION})",
                s.schema_version
            ),
        );
    }
    limits::check_numbers(&mut c, s);
    if c.finite("physics.dt_secs", s.physics.dt_secs)
        && !(MIN_DT_SECS..=MAX_DT_SECS).contains(&s.physics.dt_secs)
    {
        c.fail(
            "physics.dt_secs",
            format!(
                "{} is out of range [{}, {}] s",
                num(s.physics.dt_secs),
                num(MIN_DT_SECS),
                num(MAX_DT_SECS)
            ),
        );
    }
    c.physics_rate_hz = 1.0 / s.physics.dt_secs;
    if !(1..=200).contains(&s.physics.solver_iterations) {
        c.fail(
            "physics.solver_iterations",
            format!("{} is out of range [1, 200]", s.physics.solver_iterations),
        );
    }
    for (i, g) in s.physics.gravity_mps2.iter().enumerate() {
        c.finite(&format!("physics.gravity_mps2[{i}]"), *g);
    }
    c.positive("physics.static_contact_hz", s.physics.static_contact_hz);
    c.closed_range(
        "physics.length_unit_m",
        s.physics.length_unit_m,
        0.0001,
        100.0,
    );
    c.positive("duration_secs", s.duration_secs);
    c.rate("output.trace_rate_hz", s.output.trace_rate_hz);
    limits::check_length(&mut c, s);
    world::check_world(&mut c, &s.world, base, s.generator.is_some());
    world::check_lights(&mut c, &s.lights);
    world::check_randomization(&mut c, &s.randomization);
    if s.robots.is_empty() {
        c.fail("robots", "a scenario needs at least one robot".into());
    }
    let mut names = BTreeSet::new();
    for (i, robot) in s.robots.iter().enumerate() {
        let p = format!("robots[{i}]");
        if !names.insert(robot.name.as_str()) {
            c.fail(
                &format!("{p}.name"),
                format!("'{}' is used twice", robot.name),
            );
        }
        robots::check_robot(&mut c, &p, robot, base);
    }
    // The number scan and a field's own check can both object to a non-finite value.
    let mut seen = BTreeSet::new();
    c.problems
        .retain(|p| seen.insert((p.field.clone(), p.message.clone())));
    c.problems
}

pub(super) struct Checker {
    pub(super) problems: Vec<Problem>,
    pub(super) physics_rate_hz: f64,
}

impl Checker {
    pub(super) fn fail(&mut self, field: &str, message: String) {
        self.problems.push(Problem {
            field: field.to_string(),
            message,
        });
    }

    pub(super) fn finite(&mut self, field: &str, v: f64) -> bool {
        if v.is_finite() {
            return true;
        }
        self.fail(field, format!("{v} is not a finite number"));
        false
    }

    pub(super) fn positive(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v <= 0.0 {
            self.fail(field, format!("{} must be positive", num(v)));
        }
    }

    pub(super) fn non_negative(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v < 0.0 {
            self.fail(field, format!("{} must not be negative", num(v)));
        }
    }

    /// `lo < v < hi`.
    pub(super) fn open_range(&mut self, field: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(field, v) && !(v > lo && v < hi) {
            self.fail(
                field,
                format!("{} is out of range ({}, {})", num(v), num(lo), num(hi)),
            );
        }
    }

    /// `lo <= v <= hi`.
    pub(super) fn closed_range(&mut self, field: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(field, v) && !(lo..=hi).contains(&v) {
            self.fail(
                field,
                format!("{} is out of range [{}, {}]", num(v), num(lo), num(hi)),
            );
        }
    }

    /// A stage rate must be an integer divisor of the physics rate: the physics rate over
    /// the stage rate is within 10^-6 of an integer (the stage's period in steps). With
    /// the physics rate at most 10^5 Hz, that is exact to far better than one step a day.
    pub(super) fn rate(&mut self, field: &str, rate_hz: f64) {
        if !self.finite(field, rate_hz) {
            return;
        }
        if rate_hz <= 0.0 {
            self.fail(field, format!("{rate_hz} must be positive"));
            return;
        }
        let physics = self.physics_rate_hz;
        if !physics.is_finite() || physics <= 0.0 {
            return; // dt is already reported
        }
        let ratio = physics / rate_hz;
        if ratio.round() < 1.0 || (ratio - ratio.round()).abs() > 1e-6 {
            self.fail(
                field,
                format!(
                    "{rate_hz} Hz is not an integer divisor of the physics rate {} Hz",
                    fmt_hz(physics)
                ),
            );
        }
    }

    pub(super) fn file(&mut self, field: &str, base: &Path, rel: &str) {
        let full = base.join(rel);
        if !full.is_file() {
            self.fail(
                field,
                format!("file '{rel}' not found (looked for {})", full.display()),
            );
        }
    }

    pub(super) fn appearance(&mut self, field: &str, a: &Appearance) {
        for (name, color) in [("color", a.color), ("secondary_color", a.secondary_color)] {
            for (k, v) in color.iter().enumerate() {
                self.closed_range(&format!("{field}.{name}[{k}]"), *v as f64, 0.0, 1.0);
            }
        }
        self.positive(
            &format!("{field}.texture_scale_m"),
            a.texture_scale_m as f64,
        );
        self.closed_range(&format!("{field}.specular"), a.specular as f64, 0.0, 1.0);
    }
}

/// `v` for a message: plain decimals between 1e-4 and 1e15, scientific notation outside
/// (`1e-300`, not three hundred zeros).
pub(super) fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

fn fmt_hz(hz: f64) -> String {
    let rounded = (hz * 1000.0).round() / 1000.0;
    format!("{rounded}")
}
