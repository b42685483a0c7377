//! The shipped differential-robot scenario drives from S to G without touching an
//! obstacle, over several seeds of obstacle jitter; odometry stays within 2 % of the path.

use std::path::Path;

use roboloop::Outcome;

#[test]
fn reaches_the_goal_without_collisions_over_seeds() {
    for seed in 0..5 {
        let m =
            roboloop::prepare(Path::new("scenes/mr_go_to_goal.ron"), Some(seed)).expect("loads");
        let (report, _) = roboloop::simulate(&m, std::io::sink()).expect("runs");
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
            "seed {seed}: odometry drift"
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
