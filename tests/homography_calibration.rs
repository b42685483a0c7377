//! The ground homography of the navigation pipeline, calibrated the way the papers do it
//! (binary-segnet-mobile-robot.txt and irdc-net-mobile-robot.txt, Eq. 11-13: DLT from the
//! inner corners of a checkerboard rendered on the floor), agrees with the analytic
//! `H = K [r1 r2 t]` from the camera intrinsics and mount within 1 px over the image.

use std::path::Path;

use nalgebra::{Isometry2, Point2, Vector2};
use roboloop::engine::rig::SensorRig;
use roboloop::engine::state::RunState;
use roboloop::engine::tick::{StageTimers, tick};
use roboloop::robots::rover::navigation::ground_homography;
use roboloop_perception::{CheckerboardSpec, CornerParams, GrayImage, calibrate_ground_homography};
use roboloop_sim::render::BackendChoice;

#[test]
fn dlt_from_a_rendered_checkerboard_matches_the_analytic_homography() {
    let m =
        roboloop::prepare(Path::new("tests/data/scenarios/checkerboard.ron"), None).expect("loads");
    let mut state = RunState::initial(&m).expect("state");
    let mut rig = SensorRig::new(&m, &state, BackendChoice::Gl)
        .expect("renderer")
        .expect("camera");
    tick(&m, &mut state, Some(&mut rig), &mut StageTimers::default());
    let frame = &rig.camera_output(0).expect("camera output").frame;
    let image = GrayImage::from_rgba8(frame.width, frame.height, &frame.color_rgba).expect("grey");

    // The robot's floor frame is the world frame at t = 0 (robot at the origin, facing +x).
    // Board: 10 cm squares centred at (0.5, 0), 0.55 m wide: inner corners 5 x 5 from
    // (0.3, -0.2) in the floor frame.
    let board = CheckerboardSpec {
        inner_cols: 5,
        inner_rows: 5,
        square_m: 0.1,
        ground_from_board: Isometry2::new(Vector2::new(0.3, -0.2), 0.0),
    };
    let analytic = ground_homography(m.robots[0].as_rover().expect("rover")).expect("analytic H");
    let calibration =
        calibrate_ground_homography(&image, &board, &analytic, &CornerParams::default())
            .expect("calibration");
    assert!(
        calibration.reprojection.rms < 0.5,
        "corner fit rms {}",
        calibration.reprojection.rms
    );

    // Over every pixel whose floor point is within 3 m, the two homographies agree.
    let inverse = analytic.inverse().expect("invertible");
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for v in 0..frame.height {
        for u in 0..frame.width {
            let px = Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5);
            let Some(ground) = inverse.apply_in_front(&px) else {
                continue;
            };
            if ground.coords.norm() > 3.0 {
                continue;
            }
            let Some(back) = calibration.homography.apply_in_front(&ground) else {
                continue;
            };
            worst = worst.max((back - px).norm());
            checked += 1;
        }
    }
    assert!(checked > 5000, "too few floor pixels checked: {checked}");
    assert!(
        worst < 1.0,
        "DLT and analytic homographies differ by up to {worst:.3} px"
    );
    eprintln!("calibrated H agrees with the analytic H within {worst:.3} px over {checked} pixels");
}

/// In the loop: a rover's rig calibrates its homography when the run starts (the default,
/// `homography: Calibrated`) to a fraction of a pixel at the corners and within 2 px of
/// the analytic one over the bird's-eye view; `homography: Analytic` skips it and runs
/// the pipeline as it was before calibration became the default, digest for digest.
#[test]
fn the_pipeline_calibrates_its_homography_by_default_and_analytic_is_the_old_pipeline() {
    use roboloop::scenario::overrides::Assignment;
    let scene = Path::new("scenes/mr_scenario2.ron");
    let calibrated = roboloop::prepare(scene, None).expect("loads");
    let state = RunState::initial(&calibrated).expect("state");
    let rig = SensorRig::new(&calibrated, &state, BackendChoice::Gl)
        .expect("renderer")
        .expect("camera");
    assert_fits(&rig, "the default lens");
    drop(rig);

    let analytic = roboloop::run::prepare_with(
        scene,
        None,
        &[
            Assignment {
                path: "robots[0].controller.homography".into(),
                value: "Analytic".into(),
            },
            // The encoders of that time: exact angles, a perfectly known robot.
            Assignment {
                path: "robots[0].sensors.encoders".into(),
                value: r#"{"counts_per_revolution": 0, "noise_std_counts": 0.0,
                    "radius_error_std": 0.0, "track_width_error_std": 0.0,
                    "calibrated_on": "Nominal"}"#
                    .into(),
            },
        ],
    )
    .expect("loads");
    let state = RunState::initial(&analytic).expect("state");
    let rig = SensorRig::new(&analytic, &state, BackendChoice::Gl)
        .expect("renderer")
        .expect("camera");
    assert!(rig.calibration(0).is_none());
    drop(rig);
    let (report, _) = roboloop::run::simulate_from(&analytic, state, BackendChoice::Gl, Vec::new())
        .expect("runs");
    // The golden digest of scenes/mr_scenario2.ron before the calibrated default (and
    // before the encoders counted and erred).
    assert_eq!(
        report.trace_sha256,
        "2def114a4aac49ea5917835d1e21c3a93917d8274670a9dec1e8ae078fa4e307"
    );
    assert!(
        !report.robots["rover"]
            .metrics
            .contains_key("homography_rms_px")
    );
}

/// A narrower lens than the shipped rovers' (60 and 45 degrees instead of 90) sees the
/// default board's near corners at the image's edge: the calibration shrinks the board
/// until every corner's windows fit, and still agrees with the analytic H.
#[test]
fn a_narrow_lens_calibrates_on_a_smaller_board() {
    use roboloop::scenario::overrides::Assignment;
    for fov in ["60.0", "45.0"] {
        let m = roboloop::run::prepare_with(
            Path::new("scenes/mr_scenario2.ron"),
            None,
            &[Assignment {
                path: "robots[0].sensors.camera.fov_deg".into(),
                value: fov.into(),
            }],
        )
        .expect("loads");
        let state = RunState::initial(&m).expect("state");
        let rig = SensorRig::new(&m, &state, BackendChoice::Gl)
            .unwrap_or_else(|e| panic!("fov {fov}: {e}"))
            .expect("camera");
        assert_fits(&rig, &format!("fov {fov}"));
    }
}

/// The rig's calibration fits its corners within 0.5 px RMS and agrees with the analytic
/// H within 2 px over the bird's-eye view's range.
fn assert_fits(rig: &SensorRig, what: &str) {
    let c = rig.calibration(0).expect("calibrated");
    assert!(
        c.reprojection_rms_px < 0.5,
        "{what}: corner rms {}",
        c.reprojection_rms_px
    );
    assert!(
        c.max_difference_px < 2.0,
        "{what}: {} px from the analytic H",
        c.max_difference_px
    );
}
