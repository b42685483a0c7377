//! The rover's ground homography calibrated the way the papers do it
//! (binary-segnet-mobile-robot.txt Fig. 10, irdc-net-mobile-robot.txt section 4.2 and
//! Eq. 11-13): a checkerboard lies on the floor in front of the robot, its camera takes
//! one frame, the board's inner corners are found to sub-pixel accuracy, and `H` is their
//! DLT fit refined by Levenberg-Marquardt.
//!
//! The calibration world is the run's own room reduced to its floor and lights: the
//! scenario with no walls, obstacles or other robots, the robot at the origin facing +x
//! and a board of 5 x 5 inner corners centred where the image's centre column meets the
//! floor at 60 % of the image height, its squares a quarter of that point's distance from
//! the camera's foot (squares of about 7 cm, 0.4 m ahead, for the shipped rovers'
//! camera). The analytic homography only predicts where each corner is to look for it;
//! the fit uses nothing but the detected pixels and the board's geometry.

use nalgebra::{Isometry2, Point2, Vector2};
use roboloop_perception::{
    CheckerboardSpec, CornerParams, GrayImage, Homography, calibrate_ground_homography,
};
use roboloop_sim::render::Renderer;
use roboloop_sim::{Appearance, SemanticClass, ShapeSpec, TextureKind};

use super::model::{Model, compile};
use super::rig::SensorRig;
use super::state::RunState;
use super::tick::{StageTimers, tick};
use crate::error::Error;
use crate::robots::RobotModel;
use crate::robots::rover::Controller;
use crate::robots::rover::navigation::ground_homography;
use crate::scenario::{ControllerSpec, HomographySource, ObstacleSpec, PerceptionSpec};

/// A calibrated ground homography and how well it fits.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// Ground (the robot's floor frame, metres) -> pixels.
    pub homography: Homography,
    /// RMS distance of the detected corners from the fitted homography's image of the
    /// board, pixels.
    pub reprojection_rms_px: f64,
    /// The largest distance between the calibrated and the analytic homography's images
    /// of a floor point, over the pixels whose floor point lies within the bird's-eye
    /// view's range, pixels.
    pub max_difference_px: f64,
}

/// Calibrates robot `index` of `model` (a rover with a camera) with the renderer in
/// `slot`, which holds it again afterwards.
pub fn calibrate(
    model: &Model,
    index: usize,
    slot: &mut Option<Renderer>,
) -> Result<Calibration, Error> {
    let fail = |why: String| {
        Error::Unsupported(format!(
            "robot '{}': calibrating the ground homography: {why} (set \
             controller.homography: Analytic to use the camera mount's)",
            model.robots[index].name()
        ))
    };
    let (world, board, analytic, range_m) =
        calibration_world(model, index).map_err(|e| fail(e.to_string()))?;
    let mut state = RunState::initial(&world).map_err(|e| fail(e.to_string()))?;
    let mut rig =
        SensorRig::with_renderer(&world, &state, slot).map_err(|e| fail(e.to_string()))?;
    tick(
        &world,
        &mut state,
        Some(&mut rig),
        &mut StageTimers::default(),
    );
    let result = rig
        .camera_output(0)
        .ok_or_else(|| fail("the camera took no frame".into()))
        .and_then(|out| {
            let f = &out.frame;
            let image = GrayImage::from_rgba8(f.width, f.height, &f.color_rgba)
                .map_err(|e| fail(e.to_string()))?;
            let fit =
                calibrate_ground_homography(&image, &board, &analytic, &CornerParams::default())
                    .map_err(|e| fail(e.to_string()))?;
            let max_difference_px =
                max_difference(&fit.homography, &analytic, f.width, f.height, range_m);
            Ok(Calibration {
                homography: fit.homography,
                reprojection_rms_px: fit.reprojection.rms,
                max_difference_px,
            })
        });
    *slot = rig.into_renderer();
    result
}

/// The calibration world of robot `index`, the board, the analytic homography (the
/// corners' prior) and the bird's-eye range.
fn calibration_world(
    model: &Model,
    index: usize,
) -> Result<(Model, CheckerboardSpec, Homography, f64), Error> {
    let RobotModel::Rover(rover) = &model.robots[index] else {
        return Err(Error::Unsupported(
            "only a wheeled robot's camera is calibrated".into(),
        ));
    };
    let camera = rover
        .camera
        .as_ref()
        .ok_or_else(|| Error::Unsupported("the robot has no camera".into()))?;
    let analytic = ground_homography(rover)?;
    let (w, h) = (
        f64::from(camera.spec.width_px),
        f64::from(camera.spec.height_px),
    );
    let centre = analytic
        .inverse()?
        .apply_in_front(&Point2::new(0.5 * w, 0.6 * h))
        .ok_or_else(|| Error::Unsupported("the camera does not see the floor".into()))?;
    let foot = camera.spec.mount_position_m[0];
    // Squares a quarter of the centre's distance, made smaller (10 % at a time) until
    // every corner's predicted pixel leaves room for its search and refinement windows
    // inside the image: a camera tilted or zoomed beyond the usual (a generated world's
    // jitter) would otherwise put the near corners at the image's edge.
    let params = CornerParams::default();
    let margin = f64::from(params.window_radius_px + params.search_radius_px + 1);
    let fits = |board: &CheckerboardSpec| {
        board.corner_ground_points().iter().all(|g| {
            analytic.apply_in_front(g).is_some_and(|p| {
                p.x >= margin && p.y >= margin && p.x <= w - margin && p.y <= h - margin
            })
        })
    };
    let mut square = (0.25 * (centre.x - foot)).clamp(0.01, 0.5);
    let (board, cx) = loop {
        // Corners at whole squares from the origin, as the procedural texture draws them.
        let cx = (centre.x / square).round() * square;
        let board = CheckerboardSpec {
            inner_cols: 5,
            inner_rows: 5,
            square_m: square,
            ground_from_board: Isometry2::new(Vector2::new(cx - 2.0 * square, -2.0 * square), 0.0),
        };
        if fits(&board) {
            break (board, cx);
        }
        square *= 0.9;
        if square < 0.01 {
            return Err(Error::Unsupported(
                "no checkerboard of 5 x 5 corners with squares of 1 cm or more fits in the \
                 camera's image"
                    .into(),
            ));
        }
    };
    let mut scenario = model.scenario.clone();
    let Some(mut robot) = scenario
        .robots
        .iter()
        .find(|r| r.name == rover.name)
        .cloned()
    else {
        return Err(Error::Unsupported(
            "the robot is not in its scenario".into(),
        ));
    };
    robot.start.position_m = [0.0, 0.0];
    robot.start.yaw_deg = 0.0;
    robot.perception = PerceptionSpec::GroundTruth;
    if let ControllerSpec::Navigation(n) = &mut robot.controller {
        n.homography = HomographySource::Analytic;
    }
    robot.task.goal = robot.task.goal.take().map(|mut g| {
        g.position_m = [cx + 4.0 * square, 0.0];
        g
    });
    scenario.robots = vec![robot];
    scenario.world.walls.clear();
    scenario.world.road = None;
    scenario.world.obstacles = vec![ObstacleSpec {
        name: "calibration_board".into(),
        shape: ShapeSpec::Box {
            half_extents_m: [2.75 * square, 2.75 * square, 0.0005],
        },
        position_m: [cx, 0.0, 0.0005],
        rpy_deg: [0.0; 3],
        appearance: Appearance {
            color: [0.95, 0.95, 0.95],
            secondary_color: [0.05, 0.05, 0.05],
            texture: TextureKind::Checkerboard,
            texture_scale_m: square as f32,
            ..Appearance::default()
        },
        class: SemanticClass::Floor,
        friction: 0.8,
        motion: None,
    }];
    scenario.randomization = Default::default();
    scenario.generator = None;
    scenario.duration_secs = 1.0;
    let range_m = match &rover.controller {
        Controller::Navigation(n) => n.tuning.view_range_m,
        _ => 2.0,
    };
    let world = compile(scenario, &model.source)?;
    Ok((world, board, analytic, range_m))
}

/// The largest distance between `a`'s and `b`'s images of a floor point, over the pixels
/// of a `w x h` image whose floor point (through `b`) lies within `range_m`.
fn max_difference(a: &Homography, b: &Homography, w: u32, h: u32, range_m: f64) -> f64 {
    let Ok(inverse) = b.inverse() else {
        return f64::NAN;
    };
    let mut worst: f64 = 0.0;
    for v in 0..h {
        for u in 0..w {
            let px = Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5);
            let Some(ground) = inverse.apply_in_front(&px) else {
                continue;
            };
            if ground.coords.norm() > range_m {
                continue;
            }
            if let Some(back) = a.apply_in_front(&ground) {
                worst = worst.max((back - px).norm());
            }
        }
    }
    worst
}
