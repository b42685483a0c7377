//! Bad scenario input is answered with one located message and a non-zero exit, never a
//! panic: unknown fields, wrong types, missing files, and out-of-range numbers each name
//! the file, the line:column and the field.

use std::path::{Path, PathBuf};
use std::process::Command;

use roboloop::Error;

const MINIMAL: &str = include_str!("data/scenarios/minimal.ron");

/// `MINIMAL` with the first occurrence of `from` replaced by `to`.
fn variant(from: &str, to: &str) -> String {
    assert!(MINIMAL.contains(from), "fixture lacks {from:?}");
    MINIMAL.replacen(from, to, 1)
}

/// The located messages for a scenario text, as `check` would print them.
fn errors(src: &str) -> Vec<String> {
    let path = Path::new("tests/data/scenarios/case.ron");
    match roboloop::scenario::parse_str(src, path) {
        Ok(_) => Vec::new(),
        Err(Error::Scenario(list)) => list.iter().map(ToString::to_string).collect(),
        Err(other) => vec![format!("unexpected error kind: {other}")],
    }
}

/// The located messages for the text `src` of the scenario file `path`, which must be
/// refused.
fn located_errors(src: &str, path: &Path) -> Vec<String> {
    match roboloop::scenario::parse_str(src, path) {
        Err(Error::Scenario(list)) => list.iter().map(ToString::to_string).collect(),
        other => panic!("expected located errors, got {other:?}"),
    }
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines()
        .position(|l| l.contains(needle))
        .map(|i| i + 1)
        .unwrap_or(0)
}

fn assert_one(src: &str, needle: &str, expected_tail: &str) {
    let errs = errors(src);
    assert_eq!(errs.len(), 1, "{errs:#?}");
    let line = line_of(src, needle);
    let prefix = format!("tests/data/scenarios/case.ron:{line}:");
    assert!(
        errs[0].starts_with(&prefix),
        "{} does not start with {prefix}",
        errs[0]
    );
    assert!(
        errs[0].ends_with(expected_tail),
        "{} does not end with {expected_tail}",
        errs[0]
    );
}

#[test]
fn the_fixture_itself_is_valid() {
    assert_eq!(errors(MINIMAL), Vec::<String>::new());
}

#[test]
fn fov_out_of_range_names_line_column_and_field() {
    let src = variant("fov_deg: 70.0", "fov_deg: 190.0");
    let errs = errors(&src);
    let line = line_of(&src, "fov_deg");
    let col = src
        .lines()
        .nth(line - 1)
        .and_then(|l| l.find("fov_deg"))
        .unwrap_or(0)
        + 1;
    assert_eq!(
        errs,
        vec![format!(
            "tests/data/scenarios/case.ron:{line}:{col}: robots[0].sensors.camera.fov_deg: 190 is out of range [1, 179]"
        )]
    );
}

#[test]
fn negative_mass_is_rejected() {
    let src = variant("chassis_mass_kg: 3.0", "chassis_mass_kg: -1.0");
    assert_one(
        &src,
        "chassis_mass_kg",
        "robots[0].kind.chassis_mass_kg: -1 must be positive",
    );
}

#[test]
fn zero_rate_is_rejected() {
    let src = variant("rate_hz: 30.0", "rate_hz: 0.0");
    assert_one(
        &src,
        "rate_hz: 0.0",
        "robots[0].sensors.camera.rate_hz: 0 must be positive",
    );
}

#[test]
fn rate_that_does_not_divide_the_physics_rate_is_rejected() {
    let src = variant("rate_hz: 30.0", "rate_hz: 25.0");
    assert_one(
        &src,
        "rate_hz: 25.0",
        "robots[0].sensors.camera.rate_hz: 25 Hz is not an integer divisor of the physics rate 240 Hz",
    );
}

#[test]
fn non_positive_dt_is_rejected() {
    let src = variant("dt_secs: 0.004166666666666667", "dt_secs: 0.0");
    assert_one(
        &src,
        "dt_secs",
        "physics.dt_secs: 0 is out of range [1e-5, 0.1] s",
    );
    let src = variant("dt_secs: 0.004166666666666667", "dt_secs: -0.01");
    assert_one(
        &src,
        "dt_secs",
        "physics.dt_secs: -0.01 is out of range [1e-5, 0.1] s",
    );
}

#[test]
fn a_world_length_unit_out_of_range_is_rejected() {
    let src = variant(
        "solver_iterations: 8)",
        "solver_iterations: 8, length_unit_m: 0.0)",
    );
    assert_one(
        &src,
        "length_unit_m",
        "physics.length_unit_m: 0 is out of range [0.0001, 100]",
    );
}

#[test]
fn nan_is_rejected() {
    let src = variant("position_m: (0.0, 1.0, 0.1)", "position_m: (0.0, NaN, 0.1)");
    assert_one(
        &src,
        "NaN",
        "world.obstacles[0].position_m[1]: NaN is not a finite number",
    );
}

#[test]
fn unknown_field_is_located() {
    let src = variant("fov_deg: 70.0", "fov_degrees: 70.0");
    let errs = errors(&src);
    assert_eq!(errs.len(), 1);
    let line = line_of(&src, "fov_degrees");
    assert!(
        errs[0].starts_with(&format!("tests/data/scenarios/case.ron:{line}:")),
        "{}",
        errs[0]
    );
    assert!(errs[0].contains("fov_degrees"), "{}", errs[0]);
    assert!(errs[0].contains("robots[0].sensors.camera"), "{}", errs[0]);
}

#[test]
fn wrong_type_is_located() {
    let src = variant("seed: 3", "seed: \"three\"");
    let errs = errors(&src);
    assert_eq!(errs.len(), 1);
    assert!(
        errs[0].starts_with(&format!(
            "tests/data/scenarios/case.ron:{}:",
            line_of(&src, "seed")
        )),
        "{}",
        errs[0]
    );
    assert!(errs[0].contains("seed"), "{}", errs[0]);
}

#[test]
fn missing_asset_file_names_the_field() {
    let src = variant(
        "shape: Box(half_extents_m: (0.1, 0.1, 0.1))",
        "shape: Mesh(path: \"no/such/mesh.obj\")",
    );
    let errs = errors(&src);
    assert_eq!(errs.len(), 1, "{errs:#?}");
    assert!(errs[0].contains("world.obstacles[0].shape.path: file 'no/such/mesh.obj' not found"));
}

#[test]
fn several_problems_are_all_reported() {
    let src =
        variant("fov_deg: 70.0", "fov_deg: 0.0").replacen("radius_m: 0.1", "radius_m: -2.0", 1);
    let errs = errors(&src);
    assert_eq!(errs.len(), 2, "{errs:#?}");
}

fn write_case(name: &str, src: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("roboloop-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(name);
    std::fs::write(&path, src).expect("write case");
    path
}

#[test]
fn the_cli_exits_non_zero_with_one_message_per_problem() {
    let bin = env!("CARGO_BIN_EXE_roboloop");
    let bad = write_case("bad_fov.ron", &variant("fov_deg: 70.0", "fov_deg: 190.0"));
    for sub in ["check", "run"] {
        let out = Command::new(bin)
            .arg(sub)
            .arg(&bad)
            .output()
            .expect("run roboloop");
        assert!(!out.status.success(), "{sub} must fail");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("bad_fov.ron:") && stderr.contains("190 is out of range [1, 179]"),
            "{sub}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let missing = Command::new(bin)
        .args(["run", "no/such/scenario.ron"])
        .output()
        .expect("run roboloop");
    assert!(!missing.status.success());
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(
        stderr.contains("no/such/scenario.ron: cannot read the scenario file"),
        "{stderr}"
    );
}

#[test]
fn cli_errors_name_each_cause_once() {
    let bin = env!("CARGO_BIN_EXE_roboloop");
    let run = |args: &[&str]| {
        let out = Command::new(bin).args(args).output().expect("run roboloop");
        assert!(!out.status.success(), "{args:?} must fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // An I/O error wrapped in ours: the file and the OS's reason, the reason once.
    let stderr = run(&["train", "--data", "no/such/dir", "--out", "x.safetensors"]);
    assert!(stderr.contains("no/such/dir/manifest.json: "), "{stderr}");
    assert_eq!(stderr.matches("(os error 2)").count(), 1, "{stderr}");
    // Options that cannot go together, before anything is rendered.
    let stderr = run(&[
        "dataset",
        "scenes/mr_corridor.ron",
        "--no-randomize",
        "--wide-colours",
        "0.5",
        "--out",
        "no/such/out",
    ]);
    assert!(
        stderr.contains("--wide-colours") && stderr.contains("--no-randomize"),
        "{stderr}"
    );
    assert!(!std::path::Path::new("no/such/out").exists());
}

/// `mr_scenario2.ron` with `fields` added to its navigation controller (after
/// `planner_rate_hz`): checks that each of `tails` is reported on their line, and returns
/// every error.
fn navigation_errors(fields: &str, tails: &[&str]) -> Vec<String> {
    let path = Path::new("scenes/mr_scenario2.ron");
    let src = std::fs::read_to_string(path).expect("scene").replacen(
        "planner_rate_hz: 2.0,",
        &format!("planner_rate_hz: 2.0, {fields}"),
        1,
    );
    let errs = located_errors(&src, path);
    let line = line_of(&src, fields);
    for tail in tails {
        assert!(
            errs.iter().any(
                |e| e.starts_with(&format!("scenes/mr_scenario2.ron:{line}:")) && e.ends_with(tail)
            ),
            "{tail} not in {errs:#?}"
        );
    }
    errs
}

#[test]
fn map_fusion_and_replanning_parameters_are_checked() {
    navigation_errors(
        "confident_range_m: -1.0, far_occupied_probability: 1.5, replan_hysteresis: -0.1,",
        &[
            "robots[0].controller.confident_range_m: -1 must not be negative",
            "robots[0].controller.far_occupied_probability: 1.5 is out of range (0.5, 1)",
            "robots[0].controller.replan_hysteresis: -0.1 must not be negative",
        ],
    );
}

#[test]
fn map_recovery_speck_and_occupancy_parameters_are_checked() {
    let errs = navigation_errors(
        "clear_map_after_secs: 0.0, mask_fill_holes_px: 200000, \
         near_free: (range_m: -0.1, probability: 0.6), \
         occupancy: (max_log_odds: -1.0, min_log_odds: 0.5),",
        &[
            "robots[0].controller.clear_map_after_secs: 0 must be positive",
            "robots[0].controller.mask_fill_holes_px: 200000 is out of range [0, 100000]",
            "robots[0].controller.near_free.range_m: -0.1 must not be negative",
            "robots[0].controller.occupancy.max_log_odds: -1 must be positive",
            "robots[0].controller.occupancy.min_log_odds: 0.5 must be negative",
        ],
    );
    assert!(
        errs.iter().any(|e| e.ends_with(
            "robots[0].controller.near_free.probability: 0.6 is out of range [0.35, 0.5]"
        )),
        "{errs:#?}"
    );
}

#[test]
fn wheel_encoder_errors_are_checked_and_only_wheeled_robots_take_them() {
    let path = Path::new("scenes/mr_scenario2.ron");
    let src = std::fs::read_to_string(path).expect("scene").replacen(
        "sensors: (",
        "sensors: (encoders: (radius_error_std: 0.5, noise_std_counts: -1.0),",
        1,
    );
    let errs = located_errors(&src, path);
    let line = line_of(&src, "radius_error_std");
    for tail in [
        "robots[0].sensors.encoders.radius_error_std: 0.5 is out of range [0, 0.1]",
        "robots[0].sensors.encoders.noise_std_counts: -1 is out of range [0, 1000]",
    ] {
        assert!(
            errs.iter().any(
                |e| e.starts_with(&format!("scenes/mr_scenario2.ron:{line}:")) && e.ends_with(tail)
            ),
            "{tail} not in {errs:#?}"
        );
    }
    let path = Path::new("scenes/uav_road.ron");
    let src = std::fs::read_to_string(path).expect("scene").replacen(
        "sensors: (",
        "sensors: (encoders: (counts_per_revolution: 0),",
        1,
    );
    let errs = located_errors(&src, path);
    assert!(
        errs.iter()
            .any(|e| e
                .ends_with("robots[0].sensors.encoders: only a wheeled robot has wheel encoders")),
        "{errs:#?}"
    );
}
