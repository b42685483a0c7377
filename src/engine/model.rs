//! The compiled scenario: everything a run needs that does not change while it runs
//! (MuJoCo's `mjModel`, Drake's `System`).
//!
//! [`compile`] turns a validated [`Scenario`] into a [`Model`] once: rates become step
//! periods, walls become boxes, meshes are loaded, and the domain randomisation is sampled
//! from the seed. The mutable side of a run is [`RunState`](crate::state::RunState).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use roboloop_control::{GoToGoal, Pose2};
use roboloop_sim::mesh_file::MeshData;
use roboloop_sim::{
    Appearance, DiffDriveParams, PhysicsSettings, SemanticClass, ShapeSpec, StaticObject,
};

use crate::error::Error;
use crate::rng::stream;
use crate::scenario::load::asset_base;
use crate::scenario::{
    CameraSpec, ControllerSpec, LightsSpec, PerceptionSpec, RandomizationSpec, RobotKind, Scenario,
};

/// The compiled, immutable description of a run.
#[derive(Clone, Debug)]
pub struct Model {
    /// The validated scenario it was compiled from (seed override applied).
    pub scenario: Scenario,
    /// The scenario file.
    pub source: PathBuf,
    /// Physics settings.
    pub physics: PhysicsSettings,
    /// Physics step, seconds.
    pub dt_secs: f64,
    /// Number of physics steps in the run.
    pub total_steps: u64,
    /// A trace row every this many steps.
    pub trace_period: u64,
    /// Ground size, look and friction (`None`: the road's grass is the ground).
    pub ground: Option<(f64, f64, Appearance, f64)>,
    /// The road, when the world has one (its objects are in `objects`).
    pub road: Option<roboloop_sim::RoadWorld>,
    /// The quadrotors.
    pub quadrotors: Vec<crate::quadrotor::QuadrotorModel>,
    /// The arms.
    pub arms: Vec<crate::arm::ArmModel>,
    /// Walls and obstacles after randomisation.
    pub objects: Vec<StaticObject>,
    /// Lights after randomisation.
    pub lights: LightsSpec,
    /// The robots.
    pub robots: Vec<RobotModel>,
}

/// The compiled description of one robot.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Unique name.
    pub name: String,
    /// Physical parameters.
    pub params: DiffDriveParams,
    /// Start pose.
    pub start: Pose2,
    /// The controller.
    pub controller: Controller,
    /// The controller runs every this many physics steps.
    pub control_period: u64,
    /// The camera, if any, with its period in steps and its sampled noise std.
    pub camera: Option<CameraModel>,
    /// Goal centre (x, y), metres.
    pub goal_m: [f64; 2],
    /// Goal radius, metres.
    pub goal_radius_m: f64,
    /// The task fails when the goal is not reached by this step.
    pub time_limit_steps: u64,
    /// Any collision fails the task.
    pub fail_on_collision: bool,
    /// Where the camera's mask comes from.
    pub perception: Perception,
    /// Class ids the mask calls positive.
    pub positive_classes: Vec<u8>,
}

/// A compiled perception choice.
#[derive(Clone, Debug)]
pub enum Perception {
    /// The renderer's labels.
    GroundTruth,
    /// A trained model, shared read-only by every run in the process that loads it.
    Model(std::sync::Arc<crate::segmentation::LoadedModel>),
}

/// A compiled controller.
#[derive(Clone, Debug)]
pub enum Controller {
    /// A waypoint follower on the ground-truth pose.
    GoToGoal(GoToGoal),
    /// The camera navigation pipeline.
    Navigation(Box<NavigationModel>),
}

/// The compiled camera navigation pipeline.
#[derive(Clone, Debug)]
pub struct NavigationModel {
    /// A* reruns every this many physics steps.
    pub plan_period: u64,
    /// World grid minimum corner, metres (the ground's corner).
    pub map_origin_m: [f64; 2],
    /// World grid size, cells (the ground at `tuning.map_resolution_m`).
    pub map_cells: [usize; 2],
    /// The scenario's tuning, with `dwa.control_period_secs` set from the controller rate.
    pub tuning: crate::scenario::NavigationSpec,
    /// Per camera frame, the factor on the log-odds of obstacle cells out of view
    /// (`exp(-frame period / obstacle_memory_secs)`); `None` keeps them.
    pub unseen_retain: Option<f32>,
}

/// A compiled camera.
#[derive(Clone, Debug)]
pub struct CameraModel {
    /// The scenario's camera.
    pub spec: CameraSpec,
    /// A frame every this many physics steps.
    pub period: u64,
    /// Colour noise std after randomisation.
    pub noise_std: f64,
    /// Exposure gain after randomisation.
    pub exposure: f64,
    /// Brightness offset after randomisation.
    pub brightness: f64,
}

/// The number of physics steps per period of a stage running at `rate_hz` (validated to
/// divide the physics rate).
pub fn period_steps(dt_secs: f64, rate_hz: f64) -> u64 {
    ((1.0 / dt_secs) / rate_hz).round().max(1.0) as u64
}

/// Compiles a validated scenario. `source` is its file (for relative asset paths).
pub fn compile(scenario: Scenario, source: &Path) -> Result<Model, Error> {
    let dt = scenario.physics.dt_secs;
    let base = asset_base(source);
    let mut objects = walls(&scenario);
    for o in &scenario.world.obstacles {
        let mesh = match &o.shape {
            ShapeSpec::Mesh { path, scale, .. } => {
                Some(MeshData::load_obj(&base.join(path), *scale)?)
            }
            _ => None,
        };
        let [r, p, y] = o.rpy_deg.map(f64::to_radians);
        objects.push(StaticObject {
            name: o.name.clone(),
            shape: o.shape.clone(),
            mesh,
            world_from_object: Isometry3::from_parts(
                Translation3::from(Vector3::from(o.position_m)),
                UnitQuaternion::from_euler_angles(r, p, y),
            ),
            appearance: o.appearance,
            class: o.class,
            friction: o.friction,
            motion: o.motion.clone(),
        });
    }
    let mut lights = scenario.lights.clone();
    randomize(&scenario, &mut objects, &mut lights);
    let road = match &scenario.world.road {
        Some(spec) => {
            let mut spec = spec.clone();
            if scenario.randomization.road_shape {
                spec.seed = spec.seed.wrapping_add(scenario.seed);
            }
            let road = roboloop_sim::RoadWorld::build(&spec)?;
            // The road's first object is its grass; an explicit ground replaces it.
            let skip = usize::from(scenario.world.ground.is_some());
            objects.extend(road.objects.iter().skip(skip).cloned());
            Some(road)
        }
        None => None,
    };
    let total_steps = (scenario.duration_secs / dt).round() as u64;
    let mut robots = Vec::new();
    let mut quadrotors = Vec::new();
    let mut arms = Vec::new();
    for r in &scenario.robots {
        let perception = match &r.perception {
            PerceptionSpec::GroundTruth => Perception::GroundTruth,
            PerceptionSpec::Model { path } => {
                Perception::Model(crate::segmentation::load_shared(&base.join(path))?)
            }
        };
        let default_class = match r.kind {
            RobotKind::DiffDrive(_) => SemanticClass::Floor,
            RobotKind::Quadrotor(_) => SemanticClass::Road,
            RobotKind::Arm(_) => SemanticClass::Workpiece,
        };
        let positive_classes: Vec<u8> = r
            .positive_classes
            .clone()
            .unwrap_or_else(|| vec![default_class])
            .into_iter()
            .map(SemanticClass::id)
            .collect();
        let camera = camera_model(&scenario, r);
        match &r.kind {
            RobotKind::DiffDrive(params) => robots.push(compile_robot(
                &scenario,
                r,
                params,
                total_steps,
                camera,
                perception,
                positive_classes,
            )?),
            RobotKind::Quadrotor(params) => quadrotors.push(crate::quadrotor::compile(
                &scenario,
                r,
                params,
                road.as_ref(),
                camera,
                perception,
                positive_classes,
            )?),
            RobotKind::Arm(spec) => {
                if !matches!(r.controller, ControllerSpec::PegInHole) {
                    return Err(Error::Unsupported(format!(
                        "robot '{}': the arm runs the PegInHole controller",
                        r.name
                    )));
                }
                arms.push(crate::arm::compile(
                    &r.name,
                    spec,
                    &scenario.physics,
                    scenario.duration_secs,
                    camera,
                    perception,
                    positive_classes,
                )?);
            }
        }
    }
    // Tags index robots: the wheeled ones first, then the quadrotors.
    for (k, q) in quadrotors.iter_mut().enumerate() {
        q.index = robots.len() + k;
    }
    for (k, a) in arms.iter_mut().enumerate() {
        a.index = robots.len() + quadrotors.len() + k;
    }
    let ground = scenario
        .world
        .ground
        .as_ref()
        .map(|g| (g.size_m[0], g.size_m[1], g.appearance, g.friction));
    Ok(Model {
        physics: scenario.physics.clone(),
        dt_secs: dt,
        total_steps,
        trace_period: period_steps(dt, scenario.output.trace_rate_hz),
        ground,
        road,
        quadrotors,
        arms,
        objects,
        lights,
        robots,
        source: source.to_path_buf(),
        scenario,
    })
}

fn walls(scenario: &Scenario) -> Vec<StaticObject> {
    scenario
        .world
        .walls
        .iter()
        .enumerate()
        .map(|(i, w)| {
            let (dx, dy) = (w.to_m[0] - w.from_m[0], w.to_m[1] - w.from_m[1]);
            let centre = Vector3::new(
                0.5 * (w.from_m[0] + w.to_m[0]),
                0.5 * (w.from_m[1] + w.to_m[1]),
                0.5 * w.height_m,
            );
            StaticObject {
                name: format!("wall{i}"),
                shape: ShapeSpec::Box {
                    half_extents_m: [0.5 * dx.hypot(dy), 0.5 * w.thickness_m, 0.5 * w.height_m],
                },
                mesh: None,
                world_from_object: Isometry3::from_parts(
                    Translation3::from(centre),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, dy.atan2(dx)),
                ),
                appearance: w.appearance,
                class: SemanticClass::Wall,
                friction: 0.8,
                motion: None,
            }
        })
        .collect()
}

/// Samples the domain randomisation from the seed: each kind of perturbation draws from its
/// own stream, so adding one never shifts another.
fn randomize(scenario: &Scenario, objects: &mut [StaticObject], lights: &mut LightsSpec) {
    let r: &RandomizationSpec = &scenario.randomization;
    let mut pose_rng = stream(scenario.seed, "randomization/obstacle_pose");
    let mut color_rng = stream(scenario.seed, "randomization/obstacle_color");
    for o in objects
        .iter_mut()
        .filter(|o| o.class != SemanticClass::Wall)
    {
        if r.obstacle_jitter_m > 0.0 {
            let j = r.obstacle_jitter_m;
            o.world_from_object.translation.x += pose_rng.random_range(-j..=j);
            o.world_from_object.translation.y += pose_rng.random_range(-j..=j);
        }
        if r.obstacle_yaw_jitter_deg > 0.0 {
            let j = r.obstacle_yaw_jitter_deg.to_radians();
            let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, pose_rng.random_range(-j..=j));
            o.world_from_object.rotation = turn * o.world_from_object.rotation;
        }
        if r.color_jitter > 0.0 {
            let j = r.color_jitter as f32;
            for c in &mut o.appearance.color {
                *c = (*c + color_rng.random_range(-j..=j)).clamp(0.0, 1.0);
            }
        }
    }
    if let Some([lo, hi]) = r.light_intensity_scale {
        let mut rng = stream(scenario.seed, "randomization/lights");
        for light in &mut lights.directional {
            light.intensity *= rng.random_range(lo..=hi) as f32;
        }
    }
}

/// A robot's camera with its randomised sensor effects.
fn camera_model(scenario: &Scenario, r: &crate::scenario::RobotSpec) -> Option<CameraModel> {
    let dt = scenario.physics.dt_secs;
    r.sensors.camera.as_ref().map(|spec| {
        let mut rng = stream(scenario.seed, &format!("randomization/camera/{}", r.name));
        let rz = &scenario.randomization;
        let mut draw = |range: Option<[f64; 2]>, own: f64| match range {
            Some([lo, hi]) => rng.random_range(lo..=hi),
            None => own,
        };
        CameraModel {
            spec: spec.clone(),
            period: period_steps(dt, spec.rate_hz),
            noise_std: draw(rz.camera_noise_std, spec.noise_std),
            exposure: draw(rz.camera_exposure, spec.exposure),
            brightness: draw(rz.camera_brightness, spec.brightness),
        }
    })
}

fn compile_robot(
    scenario: &Scenario,
    r: &crate::scenario::RobotSpec,
    params: &DiffDriveParams,
    total_steps: u64,
    camera: Option<CameraModel>,
    perception: Perception,
    positive_classes: Vec<u8>,
) -> Result<RobotModel, Error> {
    let dt = scenario.physics.dt_secs;
    let goal = r.task.goal.as_ref().ok_or_else(|| {
        Error::Unsupported(format!(
            "robot '{}': the wheeled robot needs task.goal",
            r.name
        ))
    })?;
    let (controller, rate_hz) = match &r.controller {
        ControllerSpec::GoToGoal {
            rate_hz,
            waypoints_m,
            tuning,
        } => (
            Controller::GoToGoal(GoToGoal {
                params: tuning.clone(),
                waypoints: waypoints_m.clone(),
                goal: goal.position_m,
                goal_tolerance_m: 0.5 * goal.radius_m,
            }),
            *rate_hz,
        ),
        ControllerSpec::Navigation(n) => {
            let g = scenario.world.ground.as_ref().ok_or_else(|| {
                Error::Unsupported(format!(
                    "robot '{}': Navigation maps world.ground, which is missing",
                    r.name
                ))
            })?;
            let cells = |size: f64| (size / n.map_resolution_m).ceil() as usize;
            let mut tuning = n.clone();
            tuning.dwa.control_period_secs = 1.0 / n.rate_hz;
            let frame_secs = r
                .sensors
                .camera
                .as_ref()
                .map_or(dt, |c| period_steps(dt, c.rate_hz) as f64 * dt);
            let unseen_retain = n
                .obstacle_memory_secs
                .map(|tau| (-frame_secs / tau).exp() as f32);
            (
                Controller::Navigation(Box::new(NavigationModel {
                    plan_period: period_steps(dt, n.planner_rate_hz),
                    map_origin_m: [-0.5 * g.size_m[0], -0.5 * g.size_m[1]],
                    map_cells: [cells(g.size_m[0]), cells(g.size_m[1])],
                    tuning,
                    unseen_retain,
                })),
                n.rate_hz,
            )
        }
        ControllerSpec::RoadFollowing(_) | ControllerSpec::PegInHole => {
            return Err(Error::Unsupported(format!(
                "robot '{}': the wheeled robot runs GoToGoal or Navigation",
                r.name
            )));
        }
    };
    let time_limit = r.task.time_limit_secs.unwrap_or(scenario.duration_secs);
    Ok(RobotModel {
        name: r.name.clone(),
        params: params.clone(),
        start: Pose2::new(
            r.start.position_m[0],
            r.start.position_m[1],
            r.start.yaw_deg.to_radians(),
        ),
        controller,
        control_period: period_steps(dt, rate_hz),
        camera,
        goal_m: goal.position_m,
        goal_radius_m: goal.radius_m,
        time_limit_steps: (time_limit / dt).round() as u64,
        fail_on_collision: r.task.fail_on_collision,
        perception,
        positive_classes,
    })
    .map(|m| RobotModel {
        time_limit_steps: m.time_limit_steps.min(total_steps),
        ..m
    })
}
