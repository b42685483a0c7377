//! `roboloop plot`: short runs written to a temporary folder get their figures as PNG and
//! SVG (decoded and checked for drawn content, not just existence); the steering figure's
//! series is the one the report's `steering_angle_max_change_rad` is computed from; a
//! hand-written `summary.json` gets the success-rate figure; bad folders and files are
//! errors that name the file.

use std::path::{Path, PathBuf};

use roboloop::tools::plot::canvas::TRAJECTORY;
use roboloop_sim::render::BackendChoice;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("roboloop-plot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Runs `scene` for `secs` simulated seconds into `dir`.
fn run(scene: &str, duration: &str, secs: f64, dir: &Path, record: bool) -> roboloop::Report {
    let path = Path::new(scene);
    let src = std::fs::read_to_string(path)
        .expect("scene")
        .replace(duration, &format!("duration_secs: {secs:.1}"));
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    let model = roboloop::engine::model::compile(scenario, path).expect("compiles");
    roboloop::run_to_dir(
        &model,
        BackendChoice::Gl,
        dir,
        record.then_some(roboloop::outputs::record::RecordFormat::Foxglove),
    )
    .expect("runs")
}

/// Asserts the PNG decodes and has pixels of more than one colour, and returns how many
/// pixels are within a few levels of `color`.
fn png_pixels_like(path: &Path, color: [u8; 3]) -> usize {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    let first = img.get_pixel(0, 0).0;
    assert!(
        img.pixels().any(|p| p.0 != first),
        "{} is blank",
        path.display()
    );
    img.pixels()
        .filter(|p| p.0.iter().zip(color).all(|(a, b)| a.abs_diff(b) <= 8))
        .count()
}

fn assert_svg_draws(path: &Path) {
    let svg = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        svg.contains("<polyline") || svg.contains("<path"),
        "{} draws no line",
        path.display()
    );
}

fn error_of(dir: &Path) -> String {
    let out = dir.join("figures");
    match roboloop::tools::plot::plot(dir, &out) {
        Ok(p) => panic!("{} plotted {:?}", dir.display(), p.files),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_wheeled_run_gets_its_trajectory_over_the_map_and_its_steering_changes() {
    let dir = temp("wheeled");
    let report = run(
        "scenes/mr_scenario2.ron",
        "duration_secs: 60.0",
        2.5,
        &dir,
        true,
    );
    let out = dir.join("figures");
    let plotted = roboloop::tools::plot::plot(&dir, &out).expect("plots");
    for stem in ["rover_trajectory", "rover_steering"] {
        let png = out.join(format!("{stem}.png"));
        assert!(plotted.files.contains(&png), "{stem}.png not listed");
        // The trajectory is drawn in its colour in both figures' PNG.
        let red = png_pixels_like(&png, [TRAJECTORY.0, TRAJECTORY.1, TRAJECTORY.2]);
        assert!(red > 50, "{stem}.png: {red} trajectory-coloured pixels");
        assert_svg_draws(&out.join(format!("{stem}.svg")));
    }
    // The recording's plans are drawn; no note says they are missing.
    assert!(
        plotted.notes.iter().all(|n| !n.contains("plans")),
        "{:?}",
        plotted.notes
    );
    let svg = std::fs::read_to_string(out.join("rover_trajectory.svg")).expect("svg");
    assert!(
        svg.contains("last global plan"),
        "no planned path in the legend"
    );
    assert!(
        svg.contains("obstacle3"),
        "the scene's obstacles are not drawn"
    );

    // The figure's delta_k are the metric's: same samples, same wrap.
    let folder = roboloop::tools::plot::inputs::read_run(&dir).expect("reads");
    let (steering, rate_hz) =
        roboloop::tools::plot::folder::steering_samples(&folder, "rover").expect("steering");
    assert!(
        rate_hz.is_some_and(|hz| (hz - 10.0).abs() < 1e-9),
        "{rate_hz:?}"
    );
    assert!(
        steering.change.len() >= 20,
        "{} changes",
        steering.change.len()
    );
    let metric = report.metrics["steering_angle_max_change_rad"];
    assert!(
        (steering.max_abs_change_rad() - metric).abs() < 1e-12,
        "figure {} vs report {metric}",
        steering.max_abs_change_rad()
    );

    // Without the recording, the figures still come, with a note on the plans.
    std::fs::remove_file(dir.join("run.mcap")).expect("rm");
    let plotted = roboloop::tools::plot::plot(&dir, &out).expect("plots");
    assert!(
        plotted.notes.iter().any(|n| n.contains("--record")),
        "{:?}",
        plotted.notes
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_quadrotor_run_gets_its_ground_track_over_the_road() {
    let dir = temp("uav");
    run(
        "scenes/uav_road.ron",
        "duration_secs: 90.0",
        1.0,
        &dir,
        false,
    );
    let out = dir.join("figs");
    let plotted = roboloop::tools::plot::plot(&dir, &out).expect("plots");
    assert!(plotted.notes.is_empty(), "{:?}", plotted.notes);
    for stem in ["uav_road", "uav_cross_track"] {
        let png = out.join(format!("{stem}.png"));
        assert!(plotted.files.contains(&png));
        png_pixels_like(&png, [0, 0, 0]);
        assert_svg_draws(&out.join(format!("{stem}.svg")));
    }
    let svg = std::fs::read_to_string(out.join("uav_road.svg")).expect("svg");
    assert!(svg.contains("centre line"), "the road is not drawn");
    let _ = std::fs::remove_dir_all(&dir);
}

const SUMMARY: &str = r#"{"groups": [
  {"scenario": "scenes/arm_peg_in_hole.ron", "config": "robots[0].perception=GroundTruth",
   "runs": 20, "successes": 17, "errors": 0, "success_rate": 0.85,
   "success_rate_ci95": [0.6396, 0.9476], "metrics": {}},
  {"scenario": "scenes/arm_peg_in_hole.ron", "config": "robots[0].perception=Model",
   "runs": 20, "successes": 20, "errors": 0, "success_rate": 1.0,
   "success_rate_ci95": [0.8389, 1.0], "metrics": {}}
]}"#;

#[test]
fn a_batch_summary_gets_success_rates_with_their_intervals() {
    let dir = temp("batch");
    std::fs::write(dir.join("summary.json"), SUMMARY).expect("write");
    let out = dir.join("figures");
    let plotted = roboloop::tools::plot::plot(&dir, &out).expect("plots");
    let png = out.join("success_rate.png");
    assert_eq!(
        plotted.files,
        vec![png.clone(), out.join("success_rate.svg")]
    );
    let [r, g, b] = [31u8, 119, 180].map(|c| ((u16::from(c) * 45 + 255 * 55) / 100) as u8);
    let bars = png_pixels_like(&png, [r, g, b]);
    assert!(bars > 1000, "{bars} bar pixels");
    let svg = std::fs::read_to_string(out.join("success_rate.svg")).expect("svg");
    assert!(svg.contains("perception=GroundTruth") && svg.contains("85 % [64, 95]"));
    assert!(svg.contains("<line") || svg.contains("<polyline") || svg.contains("<path"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_folders_and_files_are_errors_that_name_the_file() {
    let missing = std::env::temp_dir().join("roboloop-plot-no-such-folder");
    let _ = std::fs::remove_dir_all(&missing);
    let e = error_of(&missing);
    assert!(
        e.contains("roboloop-plot-no-such-folder") && e.contains("no such folder"),
        "{e}"
    );

    let empty = temp("empty");
    let e = error_of(&empty);
    assert!(e.contains("report.json") && e.contains("neither"), "{e}");

    let bad = temp("bad-report");
    std::fs::write(bad.join("report.json"), "{ not json").expect("write");
    std::fs::write(bad.join("trace.csv"), "t_secs\n0\n").expect("write");
    let e = error_of(&bad);
    assert!(e.contains("report.json") && e.contains("line 1"), "{e}");

    let no_report = temp("no-report");
    std::fs::write(no_report.join("trace.csv"), "t_secs\n0\n").expect("write");
    let e = error_of(&no_report);
    assert!(e.contains("report.json"), "{e}");

    let runs = temp("empty-runs");
    std::fs::write(runs.join("runs.jsonl"), "").expect("write");
    let e = error_of(&runs);
    assert!(
        e.contains("runs.jsonl") && e.contains("no finished run"),
        "{e}"
    );

    let summary = temp("bad-summary");
    std::fs::write(summary.join("summary.json"), r#"{"groups": 3}"#).expect("write");
    let e = error_of(&summary);
    assert!(e.contains("summary.json"), "{e}");

    for d in [empty, bad, no_report, runs, summary] {
        let _ = std::fs::remove_dir_all(d);
    }
}
