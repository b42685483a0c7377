//! Roads for the quadrotor (`generator: Roads(..)`): the road's shape (width, curves,
//! their radius and heading change), its surface (asphalt, concrete or dirt, with or
//! without paint), the terrain beside it (grass or soil), the lights and the camera's
//! jitter. The template's `world.road` is the base the draws start from; the ranges are
//! the fields of [`RoadsSpec`] and are listed in `docs/generator.md`.

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use roboloop_sim::{RoadSpec, TextureKind};
use serde::{Deserialize, Serialize};

use super::colour;
use super::looks::{CameraJitter, jitter_camera, lights};
use crate::rng::stream;
use crate::scenario::{RobotKind, Scenario};

/// A road surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Surface {
    /// Dark grey asphalt.
    Asphalt,
    /// Light grey concrete.
    Concrete,
    /// Brown earth (never painted).
    Dirt,
}

/// The distributions of generated roads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadsSpec {
    /// Road width, metres, drawn from this range.
    pub width_m: [f64; 2],
    /// Curves after the lead-in, drawn from this range.
    pub curves: [usize; 2],
    /// Smallest radius of curvature, metres, drawn from this range.
    pub min_radius_m: [f64; 2],
    /// Largest heading change of one curve, degrees, drawn from this range (each curve's
    /// change is then drawn from [15, that]).
    pub max_heading_change_deg: [f64; 2],
    /// Surfaces to draw from (uniformly).
    pub surfaces: Vec<Surface>,
    /// Probability that a paved road is painted (dashed centre line, solid edges).
    pub painted_probability: f64,
    /// Probability that the terrain is bare soil instead of grass.
    pub soil_probability: f64,
    /// Directional lights, drawn from this range.
    pub lights: [usize; 2],
    /// Light colour temperature, kelvin, drawn from this range.
    pub light_kelvin: [f64; 2],
    /// Intensity of each light, drawn from this range.
    pub light_intensity: [f64; 2],
    /// Ambient light level, drawn from this range.
    pub ambient: [f64; 2],
    /// The camera's jitter.
    pub camera: CameraJitter,
}

impl Default for RoadsSpec {
    fn default() -> Self {
        Self {
            width_m: [3.5, 7.0],
            curves: [2, 5],
            min_radius_m: [25.0, 60.0],
            max_heading_change_deg: [30.0, 60.0],
            surfaces: vec![Surface::Asphalt, Surface::Concrete, Surface::Dirt],
            painted_probability: 0.7,
            soil_probability: 0.3,
            lights: [1, 2],
            light_kelvin: [3500.0, 6500.0],
            light_intensity: [0.5, 1.0],
            ambient: [0.2, 0.5],
            camera: CameraJitter {
                mount_height_m: 0.0,
                tilt_deg: 2.0,
                fov_deg: 3.0,
                ..CameraJitter::default()
            },
        }
    }
}

/// Fills `scenario` (a copy of the template) with a road drawn from `spec` and its seed.
pub fn generate(spec: &RoadsSpec, scenario: &mut Scenario) -> Result<(), String> {
    check(spec)?;
    let seed = scenario.seed;
    let mut road = scenario.world.road.clone().unwrap_or_default();
    draw_shape(spec, &mut road, &mut stream(seed, "generator/road_shape"));
    draw_looks(spec, &mut road, &mut stream(seed, "generator/road_looks"));
    scenario.world.road = Some(road);
    scenario.lights = lights(
        spec.lights,
        spec.light_kelvin,
        spec.light_intensity,
        spec.ambient,
        &mut stream(seed, "generator/lights"),
    );
    let mut rng = stream(seed, "generator/camera");
    for robot in scenario
        .robots
        .iter_mut()
        .filter(|r| matches!(r.kind, RobotKind::Quadrotor(_)))
    {
        if let Some(cam) = robot.sensors.camera.as_mut() {
            jitter_camera(&spec.camera, cam, &mut rng);
        }
    }
    Ok(())
}

fn check(spec: &RoadsSpec) -> Result<(), String> {
    let ordered = |name: &str, r: [f64; 2], lo: f64, hi: f64| {
        super::ordered_range(&format!("Roads.{name}"), r, lo, hi)
    };
    ordered("width_m", spec.width_m, 1.0, 30.0)?;
    ordered("min_radius_m", spec.min_radius_m, 5.0, 1000.0)?;
    ordered(
        "max_heading_change_deg",
        spec.max_heading_change_deg,
        15.0,
        120.0,
    )?;
    ordered("light_kelvin", spec.light_kelvin, 1000.0, 40000.0)?;
    ordered("light_intensity", spec.light_intensity, 0.0, 10.0)?;
    ordered("ambient", spec.ambient, 0.0, 1.0)?;
    if spec.curves[0] > spec.curves[1] || spec.curves[1] > 20 {
        return Err(format!(
            "Roads.curves: {:?} must be within [0, 20]",
            spec.curves
        ));
    }
    if spec.lights[0] == 0 || spec.lights[0] > spec.lights[1] || spec.lights[1] > 8 {
        return Err(format!(
            "Roads.lights: {:?} must be within [1, 8]",
            spec.lights
        ));
    }
    if spec.surfaces.is_empty() {
        return Err("Roads.surfaces: at least one surface".into());
    }
    for (name, p) in [
        ("painted_probability", spec.painted_probability),
        ("soil_probability", spec.soil_probability),
    ] {
        if !(0.0..=1.0).contains(&p) {
            return Err(format!("Roads.{name} must be in [0, 1]"));
        }
    }
    Ok(())
}

fn draw_shape(spec: &RoadsSpec, road: &mut RoadSpec, rng: &mut ChaCha8Rng) {
    road.points_m.clear();
    road.seed = rng.random();
    road.width_m = rng.random_range(spec.width_m[0]..=spec.width_m[1]);
    road.marking_offset_m = 0.45 * road.width_m;
    road.num_curves = rng.random_range(spec.curves[0]..=spec.curves[1]);
    road.min_radius_m = rng.random_range(spec.min_radius_m[0]..=spec.min_radius_m[1]);
    let max_turn =
        rng.random_range(spec.max_heading_change_deg[0]..=spec.max_heading_change_deg[1]);
    road.heading_change_deg = [15.0, max_turn];
}

fn draw_looks(spec: &RoadsSpec, road: &mut RoadSpec, rng: &mut ChaCha8Rng) {
    let surface = *spec.surfaces.choose(rng).unwrap_or(&Surface::Asphalt);
    let v = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| rng.random_range(lo..=hi);
    road.road_color = match surface {
        Surface::Asphalt => colour::hsv(v(rng, 0.0, 1.0), v(rng, 0.0, 0.1), v(rng, 0.1, 0.3)),
        Surface::Concrete => colour::hsv(v(rng, 0.05, 0.15), v(rng, 0.0, 0.15), v(rng, 0.45, 0.75)),
        Surface::Dirt => colour::hsv(v(rng, 0.05, 0.11), v(rng, 0.3, 0.6), v(rng, 0.25, 0.55)),
    };
    let painted = surface != Surface::Dirt && rng.random::<f64>() < spec.painted_probability;
    road.surface_texture = match (painted, surface) {
        (true, _) => TextureKind::RoadMarkings,
        (false, Surface::Dirt) => TextureKind::Soil,
        (false, _) => TextureKind::Asphalt,
    };
    road.paint_color = if rng.random::<bool>() {
        [0.95, 0.95, 0.9]
    } else {
        [0.95, 0.8, 0.2]
    };
    let soil = rng.random::<f64>() < spec.soil_probability;
    road.terrain_texture = if soil {
        TextureKind::Soil
    } else {
        TextureKind::Grass
    };
    let base = if soil {
        colour::hsv(v(rng, 0.05, 0.12), v(rng, 0.3, 0.7), v(rng, 0.2, 0.5))
    } else {
        colour::hsv(v(rng, 0.17, 0.35), v(rng, 0.4, 0.8), v(rng, 0.25, 0.6))
    };
    road.grass_colors = [base, colour::shade(base, v(rng, 1.1, 1.5))];
    road.grass_scale_m = v(rng, 0.5, 2.0);
}
