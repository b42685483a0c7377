//! The arm's peg-in-hole loop in a rapier world: five holes with 0.5 mm radial clearance,
//! hole estimates off by a seeded error, touch-down search and admittance insertion.

use std::path::Path;

use roboloop::engine::state::RunState;
use roboloop::run::simulate_from;
use roboloop_sim::render::BackendChoice;

fn run(src: &str) -> (roboloop::Report, Vec<u8>) {
    let path = Path::new("scenes/arm_peg_in_hole.ron");
    let scenario = roboloop::scenario::parse_str(src, path).expect("valid");
    let model = roboloop::engine::model::compile(scenario, path).expect("compiles");
    let state = RunState::initial(&model).expect("state");
    simulate_from(&model, state, BackendChoice::Gl, Vec::new()).expect("runs")
}

fn scene() -> String {
    std::fs::read_to_string("scenes/arm_peg_in_hole.ron").expect("scene")
}

#[test]
fn the_arm_fills_all_five_holes_and_repeats_bit_for_bit() {
    let (a, ta) = run(&scene());
    let m = |k: &str| a.metrics[k];
    assert_eq!(a.outcome, roboloop::Outcome::Success, "{}", a.reason);
    assert_eq!(m("holes_inserted"), 5.0);
    // Strict criterion: the axis within clearance (0.5 mm) + 0.2 mm of the true axis.
    assert!(m("axis_offset_max_mm") < 0.7, "{}", m("axis_offset_max_mm"));
    assert!(
        m("hole_estimate_error_mm_mean") > 0.2,
        "the estimates must be off"
    );
    let (b, tb) = run(&scene());
    assert!(ta == tb, "two runs differ");
    assert_eq!(a.trace_sha256, b.trace_sha256);
}

/// The paper's closed-loop IK (Eq. 5, K = 150 I, k = 5) instead of ours for the approach,
/// search and insertion: the same five holes, within the same strict criterion.
#[test]
fn the_papers_closed_loop_ik_fills_all_five_holes() {
    let src = scene().replace(
        "kind: Arm(",
        "kind: Arm(\n            ik: (method: Clik(position_gain_per_s: 150.0, alignment_gain_per_s: 5.0)),",
    );
    assert!(src.contains("Clik"), "the scene's arm entry moved");
    let (a, _) = run(&src);
    assert_eq!(a.outcome, roboloop::Outcome::Success, "{}", a.reason);
    assert_eq!(a.metrics["holes_inserted"], 5.0);
    assert!(
        a.metrics["axis_offset_max_mm"] < 0.7,
        "{}",
        a.metrics["axis_offset_max_mm"]
    );
    // The run with our damped least squares is the scene's golden (tests/determinism.rs
    // runs it).
    let dls = std::fs::read_to_string("tests/data/golden/arm_peg_in_hole.sha256").expect("golden");
    assert_ne!(a.trace_sha256, dls.trim(), "the IK option changed nothing");
}

#[test]
fn an_unstable_closed_loop_ik_gain_is_refused_by_name() {
    let src = scene().replace(
        "kind: Arm(",
        "kind: Arm(\n            ik: (method: Clik(position_gain_per_s: 5000.0)),",
    );
    let path = Path::new("scenes/arm_peg_in_hole.ron");
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    let err = roboloop::engine::model::compile(scenario, path)
        .expect_err("refused")
        .to_string();
    assert!(
        err.contains("position_gain_per_s") && err.contains("unstable"),
        "{err}"
    );
}

#[test]
fn estimates_beyond_the_search_radius_fail_with_a_named_reason() {
    // 2 cm estimate errors: far outside the 4 mm search spiral.
    let src = scene()
        .replace("estimate_error_std_m: 0.001", "estimate_error_std_m: 0.02")
        .replace("duration_secs: 90.0", "duration_secs: 40.0");
    let (report, _) = run(&src);
    assert_eq!(report.outcome, roboloop::Outcome::Failure);
    assert!(report.metrics["holes_inserted"] < 5.0);
    assert!(!report.reason.is_empty());
}

#[test]
fn physics_that_cannot_insert_is_refused_by_name() {
    let src = scene().replace("contact_recycling: false", "contact_recycling: true");
    let path = Path::new("scenes/arm_peg_in_hole.ron");
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    let err = roboloop::engine::model::compile(scenario, path)
        .expect_err("refused")
        .to_string();
    assert!(err.contains("contact_recycling"), "{err}");
}
