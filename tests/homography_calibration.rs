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
