//! The camera-rotation study (irdc-net-mobile-robot.txt Table 4, `roboloop camera-study`):
//! turning the camera away from the pose its ground homography was made for must cost
//! bird's-eye accuracy on both axes, and the unrotated camera must be exactly the running
//! pipeline's camera (the same frame and mask as the sensor rig's at the start pose), so
//! with ground-truth labels its accuracy is 100 %.
//!
//! One test function: each study and each rig opens a render device, and this keeps them
//! from opening in parallel threads.

use std::path::Path;

use roboloop::engine::rig::SensorRig;
use roboloop::engine::state::RunState;
use roboloop::engine::tick::{StageTimers, tick};
use roboloop::tools::camera_study::{
    Axis, StudyCamera, StudyOptions, nominal_camera, run_study, world_with_robot,
};

const GL: roboloop_sim::render::BackendChoice = roboloop_sim::render::BackendChoice::Gl;

#[test]
fn rotation_costs_accuracy_and_zero_rotation_is_the_pipeline() {
    let m = roboloop::prepare(Path::new("scenes/mr_scenario2.ron"), None).expect("loads");
    let report = run_study(
        &m,
        &StudyOptions {
            frames: 6,
            angles_rad: vec![0.05, 0.15],
            backend: GL,
        },
    )
    .expect("study runs");
    assert_eq!(report.frames, 6);
    assert_eq!(report.perception, "labels");
    assert!(
        report.cells_compared > 6 * 5_000,
        "{}",
        report.cells_compared
    );
    let accuracy = |axis: Axis, angle: f64| {
        report
            .rows
            .iter()
            .find(|r| r.axis == axis && r.angle_rad == angle)
            .map(|r| r.accuracy)
            .expect("row")
    };
    for axis in [Axis::X, Axis::Y] {
        assert_eq!(accuracy(axis, 0.0), 1.0, "{}", report.table());
        assert!(
            accuracy(axis, 0.15) < accuracy(axis, 0.05) && accuracy(axis, 0.05) < 1.0,
            "{}",
            report.table()
        );
        assert!(accuracy(axis, 0.15) < 0.99, "{}", report.table());
    }
    // Poses come from the seed alone.
    let again = run_study(
        &m,
        &StudyOptions {
            frames: 2,
            angles_rad: vec![],
            backend: GL,
        },
    )
    .expect("study runs");
    assert_eq!(again.poses[..], report.poses[..2]);

    // The study's unrotated camera at the start pose sees what the rig's camera saw in the
    // first tick of a run: the same mask, pixel for pixel.
    let mut state = RunState::initial(&m).expect("state");
    let mut rig = SensorRig::new(&m, &state, GL)
        .expect("rig")
        .expect("a camera");
    let ending = tick(&m, &mut state, Some(&mut rig), &mut StageTimers::default());
    assert!(ending.is_none());
    let pipeline = rig.camera_output(0).expect("rover's camera").floor.clone();
    let robot = m.robots[0].as_rover().expect("rover");
    let camera = robot.camera.as_ref().expect("camera");
    let (world, world_from_body) = world_with_robot(&m, 0, robot.start).expect("world");
    let mut study = StudyCamera::new(&m, robot, camera, GL).expect("renderer");
    let view = study.scene(&world).expect("scene");
    let mut rng = roboloop::rng::stream(0, "unused: no camera noise in mr_scenario2");
    let (mask, _) = study
        .shoot(
            &view,
            nominal_camera(camera, world_from_body),
            &robot.positive_classes,
            &mut rng,
        )
        .expect("frame");
    assert_eq!((mask.width, mask.height), (pipeline.width, pipeline.height));
    assert!(
        mask.data == pipeline.data,
        "the study's camera is not the rig's"
    );
    assert!(pipeline.data.contains(&0) && pipeline.data.iter().any(|&v| v != 0));
}
