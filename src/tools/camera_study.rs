//! The camera-rotation study of irdc-net-mobile-robot.txt Section 4.3, Table 4: how the
//! bird's-eye floor mask degrades when the camera turns away from the pose its ground
//! homography was computed for (the paper's "steering angle changing" with the camera pose
//! fixed to the robot).
//!
//! Frames: `frames` robot poses drawn from the seed (stream `camera_study/poses`), uniformly
//! over the true-map cells (t = 0, the pipeline's map resolution) that a disc of the
//! robot's radius can reach from its start, yaw uniform in [-pi, pi). For each pose the
//! world is rebuilt with the robot standing there (every obstacle at its t = 0 pose) and
//! its camera renders:
//!
//! - the reference: the nominal camera (the scenario's mount and tilt), its ground-truth
//!   labels (the robot's positive classes) projected through the nominal ground homography
//!   `H` ([`crate::robots::rover::navigation::ground_homography`]) onto the pipeline's bird's-eye grid
//!   (`view_range_m` ahead and to either side, cells of `map_resolution_m`), each cell
//!   floor or not floor ([`ObstacleMode::Footprint`]);
//! - for each axis and angle `a`: the camera rotated about its own x axis (OpenCV x
//!   right: `+a` tilts it up) or its own y axis (y down: `+a` pans it right),
//!   `world_from_camera * R(a)`, its mask made the way the robot's perception makes it (the
//!   labels, or its model on the colour image after the camera's sensor effects) and
//!   projected with the same nominal `H`, as a robot whose camera moved on its mount would.
//!
//! Accuracy at `(axis, a)` = cells whose floor / not-floor value equals the reference's,
//! divided by the cells compared, pooled over all frames; the cells compared are those the
//! nominal camera sees (in range and inside the image), the same for every angle. Floor
//! IoU = |floor(a) and floor(ref)| / |floor(a) or floor(ref)| over the same cells. At
//! `a = 0` the camera is the nominal one and the mask is the pipeline's own: with
//! ground-truth perception the accuracy is 100 % by construction (as Table 4's first row),
//! so the table isolates the effect of the rotation; with a model it starts at the model's
//! bird's-eye accuracy.
//!
//! Not done here: other robots of the scenario are left out of the rebuilt world, moving
//! obstacles stand at their start, and nothing is simulated (no physics step, no control).
//! A new [`SceneView`] is uploaded per frame (a few small meshes each).

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::Rng;
use roboloop_control::{GridMap, InflationParams, Pose2};
use roboloop_perception::{BevGrid, BevProjector, BevSpec, CellObservation, ObstacleMode};
use roboloop_sim::render::{BackendChoice, Renderer};
use roboloop_sim::scene_view::{LightSpec, robot_from_camera};
use roboloop_sim::{DiffDriveRobot, SceneView, SemanticClass, SimWorld};
use serde::Serialize;

use crate::engine::model::Model;
use crate::error::Error;
use crate::rng::stream;
use crate::robots::rover::{Controller, RoverModel};
use crate::robots::{CameraModel, CameraOutput, Shooter};

/// The angles of Table 4 (both axes' values together, up to 0.15 rad), radians.
pub const DEFAULT_ANGLES_RAD: [f64; 11] = [
    0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.07, 0.09, 0.10, 0.12, 0.15,
];

/// Table 4 of irdc-net-mobile-robot.txt as extracted: (axis, angle rad, accuracy %). The
/// extraction gives no value for the y axis at 0.00.
pub const PAPER_TABLE_4: [(Axis, f64, f64); 15] = [
    (Axis::X, 0.00, 100.0),
    (Axis::X, 0.01, 96.5),
    (Axis::X, 0.02, 93.2),
    (Axis::X, 0.03, 91.4),
    (Axis::X, 0.04, 88.6),
    (Axis::X, 0.05, 85.3),
    (Axis::X, 0.07, 82.5),
    (Axis::X, 0.09, 81.1),
    (Axis::Y, 0.03, 99.0),
    (Axis::Y, 0.05, 94.6),
    (Axis::Y, 0.07, 92.4),
    (Axis::Y, 0.09, 90.2),
    (Axis::Y, 0.10, 87.8),
    (Axis::Y, 0.12, 83.2),
    (Axis::Y, 0.15, 80.1),
];

/// A camera axis (OpenCV camera frame: x right, y down, z forward).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// About the camera's x axis: pitch (`+a` tilts the optical axis up).
    X,
    /// About the camera's y axis: pan (`+a` turns the optical axis right).
    Y,
}

impl Axis {
    fn unit(self) -> nalgebra::Unit<Vector3<f64>> {
        match self {
            Axis::X => Vector3::x_axis(),
            Axis::Y => Vector3::y_axis(),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
        }
    }
}

/// What the study renders.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// Robot poses (frames) to render, >= 1 (e.g. 40).
    pub frames: usize,
    /// Rotation angles per axis, radians (e.g. [`DEFAULT_ANGLES_RAD`]); 0 is added if
    /// missing.
    pub angles_rad: Vec<f64>,
    /// Render backend.
    pub backend: BackendChoice,
}

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StudyRow {
    /// The rotation axis.
    pub axis: Axis,
    /// The rotation angle, radians.
    pub angle_rad: f64,
    /// Cells agreeing with the reference / cells compared, pooled over frames, in [0, 1].
    pub accuracy: f64,
    /// IoU of the floor cells against the reference's, pooled over frames (1 when neither
    /// has a floor cell).
    pub floor_iou: f64,
    /// Table 4's accuracy at this axis and angle, percent, where it has one.
    pub paper_accuracy_percent: Option<f64>,
}

/// The study's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StudyReport {
    /// The scenario's name.
    pub scenario: String,
    /// The seed the poses were drawn from.
    pub seed: u64,
    /// The robot whose camera was studied.
    pub robot: String,
    /// `labels` or `model`.
    pub perception: String,
    /// Frames (poses) rendered.
    pub frames: usize,
    /// The poses, (x m, y m, yaw rad).
    pub poses: Vec<[f64; 3]>,
    /// Bird's-eye grid: cells along x (ahead) and y.
    pub grid_cells: [u32; 2],
    /// Bird's-eye cell side, metres.
    pub cell_m: f64,
    /// Cells compared, summed over frames (the same for every row).
    pub cells_compared: u64,
    /// The rows, axis x first, angles ascending.
    pub rows: Vec<StudyRow>,
}

/// Pooled counts of one (axis, angle).
#[derive(Clone, Copy, Debug, Default)]
struct Tally {
    agree: u64,
    compared: u64,
    floor_both: u64,
    floor_either: u64,
}

impl Tally {
    fn add(&mut self, mask: &BevGrid, reference: &BevGrid) {
        for (&m, &r) in mask.cells.iter().zip(&reference.cells) {
            if r == CellObservation::Unknown {
                continue;
            }
            let (mf, rf) = (m == CellObservation::Free, r == CellObservation::Free);
            self.compared += 1;
            self.agree += u64::from(mf == rf);
            self.floor_both += u64::from(mf && rf);
            self.floor_either += u64::from(mf || rf);
        }
    }
}

/// The studied robot: the first wheeled robot with a camera.
fn studied_robot(model: &Model) -> Result<(usize, &RoverModel, &CameraModel), Error> {
    model
        .robots
        .iter()
        .enumerate()
        .filter_map(|(i, r)| Some((i, r.as_rover()?)))
        .find_map(|(i, r)| r.camera.as_ref().map(|c| (i, r, c)))
        .ok_or_else(|| {
            Error::Unsupported(format!(
                "scenario '{}' has no wheeled robot with a camera",
                model.scenario.name
            ))
        })
}

/// The pipeline's bird's-eye grid (as [`crate::robots::rover::navigation::NavScratch::new`] builds it),
/// marking every non-floor cell.
pub fn bev_spec(robot: &RoverModel) -> BevSpec {
    let tuning = match &robot.controller {
        Controller::Navigation(n) => n.tuning.clone(),
        Controller::GoToGoal(_) | Controller::External => {
            crate::scenario::NavigationSpec::default()
        }
    };
    let cells = (tuning.view_range_m / tuning.map_resolution_m).ceil() as u32;
    BevSpec {
        cells_x: cells,
        cells_y: 2 * cells,
        cell_m: tuning.map_resolution_m,
        origin_m: nalgebra::Point2::new(0.0, -f64::from(cells) * tuning.map_resolution_m),
        max_range_m: tuning.view_range_m,
        obstacles: ObstacleMode::Footprint,
        viewpoint_m: robot
            .camera
            .as_ref()
            .map_or(nalgebra::Point2::origin(), |c| {
                nalgebra::Point2::new(c.spec.mount_position_m[0], c.spec.mount_position_m[1])
            }),
    }
}

/// `frames` poses drawn from `seed`, uniformly over the cells a disc of the robot's radius
/// reaches from its start on the true map (walls and obstacles at t = 0).
pub fn sample_poses(
    model: &Model,
    robot: &RoverModel,
    frames: usize,
    seed: u64,
) -> Result<Vec<Pose2>, Error> {
    let Some((sx, sy, ..)) = model.ground else {
        return Err(Error::Unsupported(
            "the camera study needs a ground (world.ground)".into(),
        ));
    };
    let (resolution_m, radius_m) = match &robot.controller {
        Controller::Navigation(n) => (n.tuning.map_resolution_m, n.tuning.dwa.robot_radius_m),
        Controller::GoToGoal(_) | Controller::External => (0.02, 0.2),
    };
    let world = static_world(model)?;
    let (width, height) = (
        (sx / resolution_m).ceil() as usize,
        (sy / resolution_m).ceil() as usize,
    );
    let mut map = GridMap::new([-0.5 * sx, -0.5 * sy], resolution_m, width, height)
        .map_err(|e| Error::Unsupported(format!("camera study map: {e}")))?;
    let geometry = *map.geometry();
    let lo = geometry.cell_to_world(geometry.cell(0));
    let hi = geometry.cell_to_world(geometry.cell(geometry.len() - 1));
    let probe = world.clearance_probe(lo, hi, 0.5 * resolution_m, |t| {
        t.class != SemanticClass::Floor && t.robot.is_none()
    });
    for i in 0..geometry.len() {
        let cell = geometry.cell(i);
        let [x, y] = geometry.cell_to_world(cell);
        if probe.within(Point3::new(x, y, 0.05), 0.5 * resolution_m) {
            map.set_obstacle(cell);
        }
    }
    let costs = map.inflate(&InflationParams {
        robot_radius_m: radius_m,
        inflation_radius_m: radius_m + resolution_m,
        ..InflationParams::default()
    });
    // Flood fill (4-connected) from the start over traversable cells.
    let start = geometry
        .world_to_cell([robot.start.x, robot.start.y])
        .filter(|&c| costs.is_traversable(c))
        .ok_or_else(|| {
            Error::Unsupported(format!(
                "robot '{}' starts outside the free floor",
                robot.name
            ))
        })?;
    let mut seen = vec![false; geometry.len()];
    let mut reachable = vec![geometry.index(start)];
    seen[geometry.index(start)] = true;
    let mut k = 0;
    while k < reachable.len() {
        let c = geometry.cell(reachable[k]);
        k += 1;
        let neighbours = [
            (c.ix.checked_add(1), Some(c.iy)),
            (c.ix.checked_sub(1), Some(c.iy)),
            (Some(c.ix), c.iy.checked_add(1)),
            (Some(c.ix), c.iy.checked_sub(1)),
        ];
        for (ix, iy) in neighbours {
            let (Some(ix), Some(iy)) = (ix, iy) else {
                continue;
            };
            let n = roboloop_control::Cell { ix, iy };
            if geometry.contains(n) && costs.is_traversable(n) && !seen[geometry.index(n)] {
                seen[geometry.index(n)] = true;
                reachable.push(geometry.index(n));
            }
        }
    }
    let mut rng = stream(seed, "camera_study/poses");
    Ok((0..frames)
        .map(|_| {
            let cell = geometry.cell(reachable[rng.random_range(0..reachable.len())]);
            let [x, y] = geometry.cell_to_world(cell);
            let h = 0.5 * resolution_m;
            Pose2 {
                x: x + rng.random_range(-h..h),
                y: y + rng.random_range(-h..h),
                yaw: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            }
        })
        .collect())
}

/// The ground, walls and obstacles of `model` at t = 0, without robots.
fn static_world(model: &Model) -> Result<SimWorld, Error> {
    let mut world = SimWorld::new(&model.physics);
    if let Some((sx, sy, appearance, friction)) = model.ground {
        world.add_ground([sx, sy], appearance, friction);
    }
    for object in &model.objects {
        world.add_object(object)?;
    }
    Ok(world)
}

/// The world with robot `index` of `model` standing at `pose`; returns its chassis pose.
pub fn world_with_robot(
    model: &Model,
    index: usize,
    pose: Pose2,
) -> Result<(SimWorld, Isometry3<f64>), Error> {
    let r = model.robots[index].as_rover().ok_or_else(|| {
        Error::Unsupported(format!("robot {index} of the model is not a wheeled robot"))
    })?;
    let mut world = static_world(model)?;
    let body = DiffDriveRobot::spawn(&mut world, &r.params, &r.name, index, pose);
    let world_from_body = world
        .body_pose(body.chassis)
        .ok_or_else(|| Error::Unsupported("the robot's chassis has no pose".into()))?;
    Ok((world, world_from_body))
}

/// The nominal camera pose on a body at `world_from_body` (the rig's, for a camera that is
/// not stabilised).
pub fn nominal_camera(camera: &CameraModel, world_from_body: Isometry3<f64>) -> Isometry3<f64> {
    let spec = &camera.spec;
    world_from_body * robot_from_camera(spec.mount_position_m, spec.tilt_down_deg.to_radians())
}

/// The camera turned about its own `axis` by `angle_rad`.
pub fn rotated(world_from_camera: Isometry3<f64>, axis: Axis, angle_rad: f64) -> Isometry3<f64> {
    world_from_camera * UnitQuaternion::from_axis_angle(&axis.unit(), angle_rad)
}

/// A renderer and scene for one world, with the camera's mask buffers. It opens its own
/// render device, outside the sensor rig's device lock: open one at a time, not from
/// several threads at once.
pub struct StudyCamera<'a> {
    renderer: Renderer,
    camera: &'a CameraModel,
    lights: Vec<LightSpec>,
    ambient: [f32; 3],
    out: CameraOutput,
}

impl<'a> StudyCamera<'a> {
    /// A renderer for the camera of robot `robot` of `model`.
    pub fn new(
        model: &Model,
        robot: &RoverModel,
        camera: &'a CameraModel,
        backend: BackendChoice,
    ) -> Result<Self, Error> {
        let lights = crate::engine::rig::light_specs(model);
        Ok(Self {
            renderer: Renderer::new(backend)?,
            camera,
            lights,
            ambient: model.lights.ambient,
            out: CameraOutput::new(camera, &robot.perception)?,
        })
    }

    /// A scene of `world` for [`StudyCamera::shoot`].
    pub fn scene(&mut self, world: &SimWorld) -> Result<SceneView, Error> {
        Ok(SceneView::new(
            &mut self.renderer,
            world,
            self.ambient,
            &self.lights,
        )?)
    }

    /// Renders `view` from `world_from_camera`, applies the camera's sensor effects with
    /// `rng`, and segments: returns (the perception's mask, the labels' mask).
    pub fn shoot(
        &mut self,
        view: &SceneView,
        world_from_camera: Isometry3<f64>,
        positive_classes: &[u8],
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<(&roboloop_perception::Mask, &roboloop_perception::Mask), Error> {
        Shooter {
            renderer: &mut self.renderer,
            view,
        }
        .shoot(self.camera, world_from_camera, &mut self.out, rng)?;
        self.out.segment(positive_classes)?;
        Ok((&self.out.floor, &self.out.truth))
    }
}

/// Runs the study on the first wheeled robot with a camera in `model`, with poses drawn
/// from the scenario's seed.
pub fn run_study(model: &Model, options: &StudyOptions) -> Result<StudyReport, Error> {
    if options.frames == 0 {
        return Err(Error::Unsupported(
            "the camera study needs --frames >= 1".into(),
        ));
    }
    let mut angles = options.angles_rad.clone();
    if let Some(a) = angles.iter().find(|a| !(a.is_finite() && a.abs() < 1.0)) {
        return Err(Error::Unsupported(format!(
            "camera study angle {a} rad is not in (-1, 1)"
        )));
    }
    angles.push(0.0);
    angles.sort_by(f64::total_cmp);
    angles.dedup();
    let (index, robot, camera) = studied_robot(model)?;
    let seed = model.scenario.seed;
    let poses = sample_poses(model, robot, options.frames, seed)?;
    let h = crate::robots::rover::navigation::ground_homography(robot)?;
    let mut projector = BevProjector::new(
        bev_spec(robot),
        camera.spec.width_px,
        camera.spec.height_px,
        &h,
    )?;
    let mut reference = projector.new_grid();
    let mut bev = projector.new_grid();
    let mut cam = StudyCamera::new(model, robot, camera, options.backend)?;
    let axes = [Axis::X, Axis::Y];
    let mut tallies = vec![[Tally::default(); 2]; angles.len()];
    for (k, pose) in poses.iter().enumerate() {
        let (world, world_from_body) = world_with_robot(model, index, *pose)?;
        let view = cam.scene(&world)?;
        let nominal = nominal_camera(camera, world_from_body);
        let noise = |k: usize| stream(seed, &format!("camera_study/noise/{k}"));
        let (mask, truth) = cam.shoot(&view, nominal, &robot.positive_classes, &mut noise(k))?;
        projector.project(truth, &mut reference)?;
        projector.project(mask, &mut bev)?;
        let at_zero = {
            let mut t = Tally::default();
            t.add(&bev, &reference);
            t
        };
        for (a, &angle) in angles.iter().enumerate() {
            for (j, &axis) in axes.iter().enumerate() {
                let tally = if angle == 0.0 {
                    at_zero
                } else {
                    let (mask, _) = cam.shoot(
                        &view,
                        rotated(nominal, axis, angle),
                        &robot.positive_classes,
                        &mut noise(k),
                    )?;
                    projector.project(mask, &mut bev)?;
                    let mut t = Tally::default();
                    t.add(&bev, &reference);
                    t
                };
                let sum = &mut tallies[a][j];
                sum.agree += tally.agree;
                sum.compared += tally.compared;
                sum.floor_both += tally.floor_both;
                sum.floor_either += tally.floor_either;
            }
        }
    }
    let mut rows = Vec::new();
    for (j, &axis) in axes.iter().enumerate() {
        for (a, &angle) in angles.iter().enumerate() {
            let t = tallies[a][j];
            rows.push(StudyRow {
                axis,
                angle_rad: angle,
                accuracy: ratio(t.agree, t.compared),
                floor_iou: ratio(t.floor_both, t.floor_either),
                paper_accuracy_percent: PAPER_TABLE_4
                    .iter()
                    .find(|(ax, an, _)| *ax == axis && (an - angle).abs() < 1e-9)
                    .map(|row| row.2),
            });
        }
    }
    let spec = projector.spec();
    Ok(StudyReport {
        scenario: model.scenario.name.clone(),
        seed,
        robot: robot.name.clone(),
        perception: match robot.perception {
            crate::robots::Perception::GroundTruth => "labels".into(),
            crate::robots::Perception::Model(..) => "model".into(),
            crate::robots::Perception::External => "external".into(),
        },
        frames: poses.len(),
        poses: poses.iter().map(|p| [p.x, p.y, p.yaw]).collect(),
        grid_cells: [spec.cells_x, spec.cells_y],
        cell_m: spec.cell_m,
        cells_compared: tallies.first().map_or(0, |t| t[0].compared),
        rows,
    })
}

/// `num / den`, 1 when `den` is 0.
fn ratio(num: u64, den: u64) -> f64 {
    if den == 0 {
        1.0
    } else {
        num as f64 / den as f64
    }
}

impl StudyReport {
    /// The table as text.
    pub fn table(&self) -> String {
        let mut s = format!(
            "camera-rotation study (irdc-net-mobile-robot.txt Table 4): {} seed {}, robot '{}', \
             {} frames at seeded poses, masks from the {}\n\
             bird's-eye grid {} x {} cells of {} m through the nominal H; accuracy = cells \
             agreeing with the nominal camera's ground-truth bird's-eye mask / {} cells \
             compared (those the nominal camera sees, pooled over frames)\n",
            self.scenario,
            self.seed,
            self.robot,
            self.frames,
            self.perception,
            self.grid_cells[0],
            self.grid_cells[1],
            self.cell_m,
            self.cells_compared,
        );
        s.push_str("| axis | angle (rad) | accuracy (%) | floor IoU | paper (%) |\n");
        s.push_str("|---|---|---|---|---|\n");
        for r in &self.rows {
            let paper = r
                .paper_accuracy_percent
                .map_or_else(|| "-".to_string(), |p| format!("{p:.1}"));
            s.push_str(&format!(
                "| {} | {:.2} | {:.2} | {:.4} | {} |\n",
                r.axis.name(),
                r.angle_rad,
                100.0 * r.accuracy,
                r.floor_iou,
                paper
            ));
        }
        s
    }
}
