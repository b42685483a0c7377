//! The compiled scenario: everything a run needs that does not change while it runs
//! (MuJoCo's `mjModel`, Drake's `System`).
//!
//! [`compile`] turns a validated [`Scenario`] into a [`Model`] once: rates become step
//! periods, walls become boxes, meshes are loaded, and the domain randomisation is sampled
//! from the seed. The mutable side of a run is [`RunState`](crate::engine::state::RunState).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use roboloop_sim::mesh_file::MeshData;
use roboloop_sim::{Appearance, PhysicsSettings, SemanticClass, ShapeSpec, StaticObject};

use crate::error::Error;
use crate::rng::stream;
use crate::robots::{RobotModel, period_steps};
use crate::scenario::load::asset_base;
use crate::scenario::{LightsSpec, RandomizationSpec, Scenario};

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
    /// Walls and obstacles after randomisation.
    pub objects: Vec<StaticObject>,
    /// Lights after randomisation.
    pub lights: LightsSpec,
    /// The robots, ordered by kind (rovers, quadrotors, arms), each kind in file order;
    /// a robot's index here is its tag in the world.
    pub robots: Vec<RobotModel>,
}

/// Compiles a validated scenario. `source` is its file (for relative asset paths). A
/// problem with a part of it (a mesh or model file it names, a robot) is reported at the
/// line of `source` that holds that part.
pub fn compile(scenario: Scenario, source: &Path) -> Result<Model, Error> {
    compile_parts(scenario, source).map_err(|e| match e {
        Error::At {
            field,
            source: cause,
        } => crate::scenario::load::located(source, field, cause.to_string()).into(),
        other => other,
    })
}

fn compile_parts(scenario: Scenario, source: &Path) -> Result<Model, Error> {
    // A template draws its world from the seed first.
    let scenario = if scenario.generator.is_some() {
        crate::scenario::generate::expand(&scenario, source)?
    } else {
        scenario
    };
    let dt = scenario.physics.dt_secs;
    let base = asset_base(source);
    let mut objects = walls(&scenario);
    for (i, o) in scenario.world.obstacles.iter().enumerate() {
        let mesh = match &o.shape {
            ShapeSpec::Mesh { path, scale, .. } => Some(
                MeshData::load_obj(&base.join(path), *scale)
                    .map_err(|e| Error::from(e).at(&format!("world.obstacles[{i}].shape.path")))?,
            ),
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
            let road = roboloop_sim::RoadWorld::build(&spec)
                .map_err(|e| Error::from(e).at("world.road"))?;
            // The road's first object is its grass; an explicit ground replaces it.
            let skip = usize::from(scenario.world.ground.is_some());
            objects.extend(road.objects.iter().skip(skip).cloned());
            Some(road)
        }
        None => None,
    };
    let total_steps = (scenario.duration_secs / dt).round() as u64;
    // Ordered by kind, each kind in file order (the sort is stable).
    let mut specs: Vec<(usize, &crate::scenario::RobotSpec)> =
        scenario.robots.iter().enumerate().collect();
    specs.sort_by_key(|(_, r)| r.kind.rank());
    let robots = specs
        .into_iter()
        .map(|(i, r)| {
            RobotModel::compile(&scenario, r, road.as_ref(), &base)
                .map_err(|e| e.at(&format!("robots[{i}]")))
        })
        .collect::<Result<Vec<_>, _>>()?;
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
