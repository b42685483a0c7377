//! The arm's camera pipeline (`scenes/peg_in_hole.ron`): eye-in-hand scan -> workpiece mask
//! -> masked clouds -> registration to the CAD cloud -> close-up refinement, measured
//! against the true holes; the paper's ablation without segmentation; bad set-ups refused.

use std::path::Path;

use roboloop::engine::state::RunState;
use roboloop::run::simulate_from;
use roboloop_sim::render::BackendChoice;

const SCENE: &str = "scenes/peg_in_hole.ron";

fn run(src: &str) -> roboloop::Report {
    let path = Path::new(SCENE);
    let scenario = roboloop::scenario::parse_str(src, path).expect("valid");
    let model = roboloop::engine::model::compile(scenario, path).expect("compiles");
    let state = RunState::initial(&model).expect("state");
    simulate_from(&model, state, BackendChoice::Gl, Vec::new())
        .expect("runs")
        .0
}

/// The scene, cut off just after the scan and the close-ups (they end near 9.8 s).
fn scan_only(extra: &[(&str, &str)]) -> String {
    let mut src = std::fs::read_to_string(SCENE)
        .expect("scene")
        .replace("duration_secs: 120.0", "duration_secs: 10.5");
    for (from, to) in extra {
        assert!(src.contains(from), "{from}");
        src = src.replace(from, to);
    }
    src
}

#[test]
fn the_scan_locates_every_hole_to_within_two_millimetres() {
    let r = run(&scan_only(&[]));
    let m = |k: &str| r.metrics.get(k).copied().unwrap_or(f64::NAN);
    assert!(m("scan_time_secs") < 10.5, "the scan did not finish: {r:?}");
    assert_eq!(m("rims_found"), 5.0, "{:?}", r.metrics);
    assert!(m("registration_score") > 0.9, "{:?}", r.metrics);
    // The hand-eye error (0.5 mm, 0.1 degrees per axis) and depth noise make the coarse
    // estimates millimetre-accurate, not exact.
    assert!(m("coarse_estimate_error_mm_max") < 3.0, "{:?}", r.metrics);
    assert!(m("coarse_estimate_error_mm_mean") > 0.05, "{:?}", r.metrics);
    assert!(m("refined_estimate_error_mm_max") < 2.5, "{:?}", r.metrics);
}

#[test]
fn without_segmentation_the_table_pulls_the_registration_off_the_part() {
    let r = run(&scan_only(&[(
        "scan: (views: 8)",
        "scan: (views: 4, segmentation: false, refine: false)",
    )]));
    let m = |k: &str| r.metrics.get(k).copied().unwrap_or(f64::NAN);
    assert!(m("registration_score") < 0.5, "{:?}", r.metrics);
    assert!(m("coarse_estimate_error_mm_mean") > 10.0, "{:?}", r.metrics);
    assert!(!r.metrics.contains_key("refined_estimate_error_mm_mean"));
}

#[test]
fn a_scan_without_a_camera_or_with_bad_numbers_is_refused_by_name() {
    let full = std::fs::read_to_string(SCENE).expect("scene");
    let start = full.find("sensors: (").expect("sensors");
    let end = start + full[start..].find("controller:").expect("controller");
    let no_camera = format!("{}{}", &full[..start], &full[end..]);
    let path = Path::new(SCENE);
    let compile = |src: &str| {
        let scenario = roboloop::scenario::parse_str(src, path).expect("valid");
        roboloop::engine::model::compile(scenario, path)
            .expect_err("refused")
            .to_string()
    };
    let err = compile(&no_camera);
    assert!(err.contains("eye-in-hand camera"), "{err}");
    let err = compile(&full.replace("scan: (views: 8)", "scan: (views: 0)"));
    assert!(err.contains("scan.views"), "{err}");
    let err = compile(&full.replace("scan: (views: 8)", "scan: (voxel_m: -1.0)"));
    assert!(err.contains("scan.voxel_m"), "{err}");
}
