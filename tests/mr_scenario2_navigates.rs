//! The camera pipeline (binary-segnet-mobile-robot.txt Scenario 2): floor labels ->
//! bird's-eye grid -> A* with a safety cost -> smoothing -> adaptive DWA drives the robot
//! from S to G without a collision, with the steering-angle variation the papers report
//! (< 0.2 rad; irdc-net-mobile-robot.txt: < 0.05 rad) over several seeds of obstacle jitter.
//! Seed 15 is one where, before obstacles were found along ground rays from the camera
//! (`roboloop_perception::ObstacleMode::NearestBoundary`), the tops of tall boxes,
//! leaning outwards in the tilted camera's image, put phantom obstacles across the gaps
//! and the robot circled until its time ran out.

use std::path::Path;

use roboloop::Outcome;

#[test]
fn reaches_the_goal_on_the_camera_alone_over_seeds() {
    for seed in [0, 3, 7, 15] {
        let m = roboloop::prepare(Path::new("scenes/mr_scenario2.ron"), Some(seed)).expect("loads");
        let (report, _) = roboloop::simulate(&m, std::io::sink()).expect("runs");
        let metric = |k: &str| report.metrics.get(k).copied().unwrap_or(f64::NAN);
        assert_eq!(
            report.outcome,
            Outcome::Success,
            "seed {seed}: {}",
            report.reason
        );
        assert_eq!(metric("collisions"), 0.0, "seed {seed}");
        // Without circling: over seeds 0..50 on the labels a run takes 15-36 s (these four
        // 15-24 s); a robot that circles or stalls beside a box takes 40 s or times out.
        assert!(
            metric("time_to_goal_secs") < 30.0,
            "seed {seed}: {}",
            metric("time_to_goal_secs")
        );
        assert!(
            metric("steering_angle_max_change_rad") < 0.2
                && metric("steering_angle_change_std_rad") < 0.05,
            "seed {seed}: max {}, std {}",
            metric("steering_angle_max_change_rad"),
            metric("steering_angle_change_std_rad")
        );
        assert!(
            metric("global_plans") >= 2.0 && metric("failed_plans") == 0.0,
            "seed {seed}"
        );
    }
}

#[test]
fn without_obstacle_boundaries_in_the_map_it_collides() {
    // A mask closing so large that it paints every obstacle as floor: the map stays empty,
    // the planners see nothing, and the robot drives into obstacle2 on its way to G. This
    // shows the pipeline's success above depends on what the camera sees.
    let path = Path::new("scenes/mr_scenario2.ron");
    let src = std::fs::read_to_string(path).expect("scene").replace(
        "planner_rate_hz: 2.0,",
        "planner_rate_hz: 2.0, mask_closing_px: 32, occupied_probability: 0.51, free_probability: 0.49,",
    );
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    let m = roboloop::engine::model::compile(scenario, path).expect("compiles");
    let (report, _) = roboloop::simulate(&m, std::io::sink()).expect("runs");
    assert!(report.metrics["collisions"] >= 1.0, "{:?}", report.metrics);
}

/// `localization: Odometry`: the map, A* and DWA run on the wheel odometry. The robot
/// still reaches the goal (judged on the true pose), on a different trajectory, and the
/// estimate it drove on ends centimetres from the truth.
#[test]
fn it_reaches_the_goal_on_its_own_odometry() {
    let odometry = run_localized("Odometry");
    assert_eq!(odometry.outcome, Outcome::Success, "{}", odometry.reason);
    // The run on the true pose is the scene's golden (tests/determinism.rs runs it).
    let truth = std::fs::read_to_string("tests/data/golden/mr_scenario2.sha256").expect("golden");
    assert_ne!(
        odometry.trace_sha256,
        truth.trim(),
        "the option changed nothing"
    );
    let error = odometry.metrics["odometry_error_m"];
    assert!(error > 0.001 && error < 0.2, "odometry error {error} m");
}

/// `localization: VisualOdometry`: ORB features on the floor, matched against a
/// key-frame and fused with the wheels, carry the pose the map, A* and DWA work on. The
/// robot reaches the goal, most frames give a motion, and the estimate ends within
/// centimetres of the truth.
#[test]
fn it_reaches_the_goal_on_visual_odometry() {
    let report = run_localized("VisualOdometry");
    assert_eq!(report.outcome, Outcome::Success, "{}", report.reason);
    let tracked = report.metrics["visual_odometry_tracked_fraction"];
    assert!(
        tracked > 0.8,
        "features gave a motion in {tracked} of the frames"
    );
    let error = report.metrics["visual_odometry_error_m"];
    assert!(
        error > 0.0 && error < 0.15,
        "visual odometry error {error} m"
    );
}

/// `mr_scenario2` on its labels with `controller.localization: <localization>`.
fn run_localized(localization: &str) -> roboloop::Report {
    let path = Path::new("scenes/mr_scenario2.ron");
    let pinned = "localization: GroundTruth,";
    let src = std::fs::read_to_string(path).expect("scene");
    assert!(src.contains(pinned), "the scene's localization entry moved");
    let src = src.replace(pinned, &format!("localization: {localization},"));
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    let m = roboloop::engine::model::compile(scenario, path).expect("compiles");
    roboloop::simulate(&m, std::io::sink()).expect("runs").0
}

/// A scene that names no localization navigates on its wheel odometry, read by the
/// default (counting, calibrated) encoders.
#[test]
fn a_scene_that_does_not_say_navigates_on_its_wheel_odometry() {
    use roboloop::scenario::{ControllerSpec, EncoderSpec, Localization};
    let path = Path::new("scenes/mr_scenario2.ron");
    let src = std::fs::read_to_string(path).expect("scene");
    assert!(src.contains("localization: GroundTruth,"));
    let src = src.replace("localization: GroundTruth,", "");
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    let robot = &scenario.robots[0];
    match &robot.controller {
        ControllerSpec::Navigation(n) => assert_eq!(n.localization, Localization::Odometry),
        other => panic!("the rover navigates, not {other:?}"),
    }
    assert_eq!(robot.sensors.encoders, EncoderSpec::default());
    assert_eq!(robot.sensors.encoders.counts_per_revolution, 4096);
}
