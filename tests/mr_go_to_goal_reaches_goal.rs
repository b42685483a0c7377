//! The shipped differential-robot scenario drives from S to G without touching an
//! obstacle, over several seeds of obstacle jitter. The odometry of a perfectly known
//! robot (ideal encoders, nominal geometry) drifts by the wheels' slip alone, within 2 %
//! of the path; on the default encoders (counting, calibrated) within 3 %.

use std::path::Path;

use roboloop::Outcome;
use roboloop::scenario::overrides::Assignment;

#[test]
fn reaches_the_goal_without_collisions_over_seeds() {
    let ideal = Assignment {
        path: "robots[0].sensors.encoders".into(),
        value: r#"{"counts_per_revolution": 0, "noise_std_counts": 0.0,
            "radius_error_std": 0.0, "track_width_error_std": 0.0,
            "calibrated_on": "Nominal"}"#
            .into(),
    };
    let scene = Path::new("scenes/mr_go_to_goal.ron");
    for seed in 0..5 {
        let m = roboloop::prepare(scene, Some(seed)).expect("loads");
        let (realistic, _) = roboloop::simulate(&m, std::io::sink()).expect("runs");
        let m = roboloop::run::prepare_with(scene, Some(seed), std::slice::from_ref(&ideal))
            .expect("loads");
        let (report, _) = roboloop::simulate(&m, std::io::sink()).expect("runs");
        assert_ne!(
            realistic.trace_sha256, report.trace_sha256,
            "seed {seed}: the encoders changed nothing"
        );
        let drift = realistic.metrics["odometry_error_m"] / realistic.metrics["path_length_m"];
        assert!(
            drift < 0.06,
            "seed {seed}: odometry drift {drift} of the path"
        );
        assert_eq!(
            report.outcome,
            Outcome::Success,
            "seed {seed}: {}",
            report.reason
        );
        let metric = |k: &str| report.metrics.get(k).copied().unwrap_or(f64::NAN);
        assert_eq!(metric("collisions"), 0.0, "seed {seed}");
        let path = metric("path_length_m");
        assert!(path > 2.4 && path < 3.5, "seed {seed}: path {path}");
        assert!(metric("time_to_goal_secs") < 15.0, "seed {seed}");
        assert!(
            metric("odometry_error_m") < 0.02 * path,
            "seed {seed}: odometry drift of a perfectly known robot"
        );
    }
}

#[test]
fn driving_into_a_box_counts_a_collision_and_can_fail_the_task() {
    // No waypoints: the straight line from S to G crosses box2, so the robot hits it.
    let src = std::fs::read_to_string("scenes/mr_go_to_goal.ron").expect("scene");
    let src = src
        .replace(
            "waypoints_m: [(-0.5, -0.12), (0.0, -0.35), (0.5, -0.15)],",
            "",
        )
        .replace("fail_on_collision: false,", "fail_on_collision: true,");
    let path = Path::new("scenes/mr_go_to_goal.ron");
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid variant");
    let m = roboloop::engine::model::compile(scenario, path).expect("compiles");
    let (report, _) = roboloop::simulate(&m, std::io::sink()).expect("runs");
    assert_eq!(report.outcome, Outcome::Failure);
    assert!(
        report.reason.contains("collided with 'box2'"),
        "{}",
        report.reason
    );
    assert!(report.metrics["collisions"] >= 1.0);
    // Sampled at the 60 Hz controller rate: within one sample's travel of the contact.
    assert!(
        report.metrics["min_clearance_m"] < 0.01,
        "{:?}",
        report.metrics
    );
    assert_eq!(report.metrics["reached_goal"], 0.0);
}
