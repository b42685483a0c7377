//! The quadrotor closed loop in a rapier world: rendered downward camera -> the learned
//! road model -> RENA -> PID guidance -> PX4-like cascade -> rotors, over the shipped
//! 150 m road.

use std::path::Path;

use roboloop::engine::state::RunState;
use roboloop::run::simulate_from;
use roboloop_sim::render::BackendChoice;

fn run(src: &str) -> (roboloop::Report, Vec<u8>) {
    let path = Path::new("scenes/uav_road.ron");
    let scenario = roboloop::scenario::parse_str(src, path).expect("valid");
    let model = roboloop::engine::model::compile(scenario, path).expect("compiles");
    let state = RunState::initial(&model).expect("state");
    simulate_from(&model, state, BackendChoice::Gl, Vec::new()).expect("runs")
}

fn scene() -> String {
    std::fs::read_to_string("scenes/uav_road.ron").expect("scene")
}

#[test]
fn the_quadrotor_follows_150_m_of_road_on_its_camera() {
    let (report, _) = run(&scene());
    let m = |k: &str| report.metrics[k];
    assert_eq!(
        report.outcome,
        roboloop::Outcome::Success,
        "{}",
        report.reason
    );
    assert!(m("distance_flown_m") >= 150.0);
    // The paper flew 150 m at 2.47 m/s; the guidance limit is 2.5 m/s.
    let v = m("mean_speed_mps");
    assert!(v > 2.3 && v <= 2.5 + 1e-9, "mean speed {v}");
    assert!(m("cross_track_max_m") < 0.5, "{}", m("cross_track_max_m"));
    assert!(
        m("altitude_rms_error_m") < 0.1,
        "{}",
        m("altitude_rms_error_m")
    );
    // The learned road model is in the loop: a few frames may show no road.
    assert!(m("no_road_frames") <= 0.01 * m("guidance_frames"));
    assert!(m("mask_iou") > 0.85, "{}", m("mask_iou"));
    assert!(m("steering_angle_max_change_rad") < 0.05);
}

#[test]
fn a_road_too_sharp_for_the_camera_is_left_with_a_named_reason() {
    // A narrow view and hairpin bends: the road leaves the image and the vehicle the road.
    let src = scene()
        .replace(
            "road: (length_m: 160.0, width_m: 5.0, num_curves: 3, min_radius_m: 35.0)",
            "road: (points_m: [(0.0, 0.0), (30.0, 0.0), (30.0, 30.0), (0.0, 30.0)], width_m: 3.0)",
        )
        .replace("fov_deg: 90.0", "fov_deg: 30.0")
        .replace("follow_road_m: 150.0", "follow_road_m: 80.0");
    let (report, _) = run(&src);
    assert_eq!(report.outcome, roboloop::Outcome::Failure);
    assert!(
        report.reason.contains("left the road") || report.reason.contains("flew"),
        "{}",
        report.reason
    );
}

#[test]
fn road_following_is_deterministic() {
    let src = scene().replace("follow_road_m: 150.0", "follow_road_m: 20.0");
    let (a, ta) = run(&src);
    let (b, tb) = run(&src);
    assert!(ta == tb);
    assert_eq!(a.trace_sha256, b.trace_sha256);
}
