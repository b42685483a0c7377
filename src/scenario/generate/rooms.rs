//! Indoor rooms for the wheeled robot (`generator: Rooms(..)`): a floor plan, walls,
//! obstacles from a library, rugs, materials, lights, a jittered camera, and the robot's
//! start and goal with a collision-free path between them. The ranges are the fields of
//! [`RoomsSpec`]; `docs/generator.md` lists them with their defaults.

use std::f64::consts::{FRAC_PI_2, TAU};

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use roboloop_sim::{Appearance, SemanticClass, ShapeSpec, TextureKind};
use serde::{Deserialize, Serialize};

use super::colour;
use super::layout::{CELL_M, Footprint, Occupancy, Plan, Rect};
use crate::rng::stream;
use crate::scenario::{
    CameraSpec, ControllerSpec, DirectionalLightSpec, GoalSpec, GroundSpec, LightsSpec,
    ObstacleSpec, RobotKind, Scenario, WallSpec,
};

/// A floor plan's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Layout {
    /// One rectangular room.
    Rectangle,
    /// Two wings at a right angle.
    LShape,
    /// A corridor with alcoves behind openings in its side walls.
    Corridor,
    /// A corridor with a second one meeting it from the side.
    TJunction,
}

/// How much the camera differs from the template's, per seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraJitter {
    /// Mount height, +- metres.
    pub mount_height_m: f64,
    /// Tilt, +- degrees.
    pub tilt_deg: f64,
    /// Horizontal field of view, +- degrees.
    pub fov_deg: f64,
    /// Colour noise standard deviation, drawn from this range.
    pub noise_std: [f64; 2],
    /// Gaussian blur, pixels, drawn from this range.
    pub blur_sigma_px: [f64; 2],
    /// Exposure gain, drawn from this range.
    pub exposure: [f64; 2],
    /// Brightness offset, drawn from this range.
    pub brightness: [f64; 2],
}

impl Default for CameraJitter {
    fn default() -> Self {
        Self {
            mount_height_m: 0.01,
            tilt_deg: 3.0,
            fov_deg: 3.0,
            noise_std: [0.0, 0.03],
            blur_sigma_px: [0.0, 0.8],
            exposure: [0.75, 1.25],
            brightness: [-0.05, 0.05],
        }
    }
}

/// The distributions of generated rooms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoomsSpec {
    /// Floor plans to draw from (uniformly).
    pub layouts: Vec<Layout>,
    /// Extent of a plan's longer side, metres, drawn from this range.
    pub size_m: [f64; 2],
    /// Obstacles per square metre of floor, drawn from this range.
    pub obstacles_per_m2: [f64; 2],
    /// At most this many obstacles (a table or chair counts once).
    pub max_obstacles: usize,
    /// Tables and chairs on legs, with tops and seats above the floor.
    pub furniture: bool,
    /// Thin poles (1-2.5 cm radius).
    pub poles: bool,
    /// Low steps (1.5-4 cm tall).
    pub steps: bool,
    /// OBJ meshes to place, relative to the scenario file; each must fit in the unit
    /// square around its origin with its base at z = 0 (it is scaled by 0.2-0.5).
    pub meshes: Vec<String>,
    /// Rugs and decals (class `Floor`), drawn from this range.
    pub rugs: [usize; 2],
    /// Directional lights, drawn from this range.
    pub lights: [usize; 2],
    /// Light colour temperature, kelvin, drawn from this range.
    pub light_kelvin: [f64; 2],
    /// Intensity of each light, drawn from this range.
    pub light_intensity: [f64; 2],
    /// Ambient light level, drawn from this range.
    pub ambient: [f64; 2],
    /// Wall height, metres, drawn from this range.
    pub wall_height_m: [f64; 2],
    /// Probability that an obstacle takes a colour close to the floor's.
    pub similar_colour_probability: f64,
    /// The camera's jitter.
    pub camera: CameraJitter,
    /// Start and goal at least this far apart, metres (less in a room too small for it).
    pub min_start_goal_m: f64,
}

impl Default for RoomsSpec {
    fn default() -> Self {
        Self {
            layouts: vec![
                Layout::Rectangle,
                Layout::LShape,
                Layout::Corridor,
                Layout::TJunction,
            ],
            size_m: [2.0, 8.0],
            obstacles_per_m2: [0.12, 0.35],
            max_obstacles: 16,
            furniture: true,
            poles: true,
            steps: true,
            meshes: Vec::new(),
            rugs: [0, 2],
            lights: [1, 3],
            light_kelvin: [2700.0, 6500.0],
            light_intensity: [0.3, 0.9],
            ambient: [0.1, 0.45],
            wall_height_m: [0.3, 1.0],
            similar_colour_probability: 0.25,
            camera: CameraJitter::default(),
            min_start_goal_m: 1.5,
        }
    }
}

/// Half the walls' thickness, metres (walls are 5 cm thick, centred on the plan's edge).
const WALL_HALF_M: f64 = 0.025;
/// Gap kept between placed objects, metres.
const GAP_M: f64 = 0.05;
/// Free radius around the start and the goal, metres.
const KEEP_CLEAR_M: f64 = 0.4;

/// Fills `scenario` (a copy of the template) with a world drawn from `spec` and its seed.
pub fn generate(spec: &RoomsSpec, scenario: &mut Scenario) -> Result<(), String> {
    check(spec)?;
    let seed = scenario.seed;
    let rover = scenario
        .robots
        .iter()
        .position(|r| matches!(r.kind, RobotKind::DiffDrive(_)))
        .ok_or("Rooms places a wheeled robot, and the template has none")?;
    if scenario
        .robots
        .iter()
        .filter(|r| matches!(r.kind, RobotKind::DiffDrive(_)))
        .count()
        > 1
    {
        return Err("Rooms places one wheeled robot, and the template has several".into());
    }
    let robot_radius_m = match &scenario.robots[rover].controller {
        ControllerSpec::Navigation(n) => n.inflation.robot_radius_m,
        _ => 0.2,
    };
    let plan = draw_plan(spec, &mut stream(seed, "generator/layout"));
    let materials = Materials::draw(spec, &mut stream(seed, "generator/materials"));
    let [sx, sy] = plan.size_m();
    scenario.world.ground = Some(GroundSpec {
        size_m: [sx + 0.6, sy + 0.6],
        appearance: materials.floor,
        friction: 0.8,
    });
    scenario.world.road = None;
    let wall_height =
        stream(seed, "generator/walls").random_range(spec.wall_height_m[0]..=spec.wall_height_m[1]);
    scenario.world.walls = plan
        .boundary_segments()
        .into_iter()
        .map(|(from_m, to_m)| WallSpec {
            from_m,
            to_m,
            height_m: wall_height,
            thickness_m: 2.0 * WALL_HALF_M,
            appearance: materials.wall,
        })
        .collect();
    let mut occupancy = Occupancy::of(&plan, WALL_HALF_M);
    let mut placement = stream(seed, "generator/placement");
    let (start, goal) = start_and_goal(spec, &occupancy, robot_radius_m, &mut placement)?;
    let keep_clear = [start, goal].map(|centre| Footprint::Disc {
        centre,
        radius: KEEP_CLEAR_M,
    });
    let mut objects = Vec::new();
    let mut obstacle_rng = stream(seed, "generator/obstacles");
    let mut look_rng = stream(seed, "generator/obstacle_looks");
    let count = ((plan.area_m2()
        * obstacle_rng.random_range(spec.obstacles_per_m2[0]..=spec.obstacles_per_m2[1]))
    .round() as usize)
        .clamp(1, spec.max_obstacles.max(1));
    for k in 0..count {
        for _ in 0..40 {
            let p = random_point(&plan, &mut obstacle_rng);
            let object = draw_object(spec, k, p, &mut obstacle_rng, &materials, &mut look_rng);
            let clear = !object.extent.iter().any(|f| occupancy.collides(f, GAP_M))
                && !object
                    .extent
                    .iter()
                    .any(|f| keep_clear.iter().any(|k| overlaps(f, k)));
            if clear {
                for f in &object.extent {
                    occupancy.mark(f);
                }
                objects.push(object);
                break;
            }
        }
    }
    // The path: drop the last-placed obstacles until the start reaches the goal.
    while !connected(&plan, &objects, start, goal, robot_radius_m) {
        if objects.pop().is_none() {
            return Err("no path from the start to the goal in an empty room".into());
        }
    }
    let mut rug_rng = stream(seed, "generator/rugs");
    let rugs = rug_rng.random_range(spec.rugs[0]..=spec.rugs[1]);
    let mut obstacles: Vec<ObstacleSpec> = (0..rugs)
        .map(|k| rug(k, &plan, &mut rug_rng, &materials))
        .collect();
    obstacles.extend(objects.into_iter().flat_map(|o| o.parts));
    scenario.world.obstacles = obstacles;
    scenario.lights = lights(
        spec.lights,
        spec.light_kelvin,
        spec.light_intensity,
        spec.ambient,
        &mut stream(seed, "generator/lights"),
    );
    place_robot(spec, scenario, rover, start, goal, seed);
    Ok(())
}

fn check(spec: &RoomsSpec) -> Result<(), String> {
    let ordered = |name: &str, r: [f64; 2], lo: f64, hi: f64| {
        if r[0] <= r[1] && r[0] >= lo && r[1] <= hi && r.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(format!(
                "Rooms.{name}: {r:?} must be an ordered range within [{lo}, {hi}]"
            ))
        }
    };
    if spec.layouts.is_empty() {
        return Err("Rooms.layouts: at least one layout".into());
    }
    ordered("size_m", spec.size_m, 2.0, 20.0)?;
    ordered("obstacles_per_m2", spec.obstacles_per_m2, 0.0, 2.0)?;
    ordered("light_kelvin", spec.light_kelvin, 1000.0, 40000.0)?;
    ordered("light_intensity", spec.light_intensity, 0.0, 10.0)?;
    ordered("ambient", spec.ambient, 0.0, 1.0)?;
    ordered("wall_height_m", spec.wall_height_m, 0.05, 5.0)?;
    ordered("camera.noise_std", spec.camera.noise_std, 0.0, 1.0)?;
    ordered("camera.blur_sigma_px", spec.camera.blur_sigma_px, 0.0, 10.0)?;
    ordered("camera.exposure", spec.camera.exposure, 0.0, 10.0)?;
    ordered("camera.brightness", spec.camera.brightness, -1.0, 1.0)?;
    if spec.lights[0] == 0 || spec.lights[0] > spec.lights[1] || spec.lights[1] > 8 {
        return Err(format!(
            "Rooms.lights: {:?} must be within [1, 8]",
            spec.lights
        ));
    }
    if spec.rugs[0] > spec.rugs[1] || spec.rugs[1] > 8 {
        return Err(format!("Rooms.rugs: {:?} must be within [0, 8]", spec.rugs));
    }
    if !(0.0..=1.0).contains(&spec.similar_colour_probability) {
        return Err("Rooms.similar_colour_probability must be in [0, 1]".into());
    }
    if !(spec.min_start_goal_m >= 0.0 && spec.min_start_goal_m.is_finite()) {
        return Err("Rooms.min_start_goal_m must be non-negative".into());
    }
    Ok(())
}

/// Metres to whole plan cells.
fn cells(m: f64) -> i32 {
    (m / CELL_M).round() as i32
}

/// A length drawn from `[a, b]` (or `b` when `a > b`), in whole cells.
fn size(rng: &mut ChaCha8Rng, a: f64, b: f64) -> i32 {
    cells(rng.random_range(a.min(b)..=b))
}

fn draw_plan(spec: &RoomsSpec, rng: &mut ChaCha8Rng) -> Plan {
    let [lo, hi] = spec.size_m;
    let layout = *spec.layouts.choose(rng).unwrap_or(&Layout::Rectangle);
    let rects = match layout {
        Layout::Rectangle => {
            let w = size(rng, lo, hi);
            vec![Rect::new(0, 0, w, size(rng, lo.max(1.5), hi))]
        }
        Layout::LShape => {
            let (w, h) = (size(rng, lo.max(3.0), hi), size(rng, lo.max(3.0), hi));
            let a = size(rng, 1.2, 0.6 * (w.min(h) as f64 * CELL_M));
            let b = size(rng, 1.2, 0.6 * (w.min(h) as f64 * CELL_M));
            vec![Rect::new(0, 0, w, a), Rect::new(0, 0, b, h)]
        }
        Layout::Corridor => {
            let (l, c) = (size(rng, lo.max(4.0), hi), size(rng, 1.2, 2.0));
            let mut rects = vec![Rect::new(0, 0, l, c)];
            for _ in 0..rng.random_range(1..=3) {
                let (w, d) = (size(rng, 0.8, 1.6), size(rng, 0.8, 1.6));
                let x = rng.random_range(0..=(l - w).max(0));
                let y = if rng.random::<bool>() { c } else { -d };
                rects.push(Rect::new(x, y, w, d));
            }
            rects
        }
        Layout::TJunction => {
            let (l, c) = (size(rng, lo.max(4.0), hi), size(rng, 1.2, 2.0));
            let (s, d) = (size(rng, 1.5, (0.6 * hi).max(1.5)), size(rng, 1.2, 2.0));
            let x = rng.random_range(l / 4..=(3 * l / 4 - d).max(l / 4));
            vec![Rect::new(0, 0, l, c), Rect::new(x, c, d, s)]
        }
    };
    Plan::of(&rects)
}

/// A uniformly drawn point inside the plan.
fn random_point(plan: &Plan, rng: &mut ChaCha8Rng) -> [f64; 2] {
    loop {
        let (x, y) = (rng.random_range(0..plan.nx), rng.random_range(0..plan.ny));
        if plan.inside[y * plan.nx + x] {
            let c = plan.centre_m(x, y);
            let j = 0.5 * CELL_M;
            return [
                c[0] + rng.random_range(-j..=j),
                c[1] + rng.random_range(-j..=j),
            ];
        }
    }
}

/// The start and the goal: cells with room for the robot, as far apart as the plan
/// allows up to `min_start_goal_m` (the best of a few draws), and connected.
fn start_and_goal(
    spec: &RoomsSpec,
    occupancy: &Occupancy,
    robot_radius_m: f64,
    rng: &mut ChaCha8Rng,
) -> Result<([f64; 2], [f64; 2]), String> {
    let roomy = occupancy.dilated(KEEP_CLEAR_M.max(robot_radius_m + CELL_M));
    let candidates: Vec<(usize, usize)> = (0..occupancy.ny)
        .flat_map(|y| (0..occupancy.nx).map(move |x| (x, y)))
        .filter(|&(x, y)| !roomy[y * occupancy.nx + x])
        .collect();
    if candidates.is_empty() {
        return Err("the plan has no room for the robot".into());
    }
    let free: Vec<bool> = occupancy
        .dilated(robot_radius_m + CELL_M)
        .iter()
        .map(|b| !b)
        .collect();
    let start_cell = *candidates.choose(rng).ok_or("no start")?;
    let reach = occupancy.reachable(&free, start_cell);
    let start = occupancy.centre_m(start_cell.0, start_cell.1);
    let mut best: Option<([f64; 2], f64)> = None;
    for _ in 0..64 {
        let &(x, y) = candidates.choose(rng).ok_or("no goal")?;
        if !reach[y * occupancy.nx + x] {
            continue;
        }
        let g = occupancy.centre_m(x, y);
        let d = (g[0] - start[0]).hypot(g[1] - start[1]);
        if best.is_none_or(|(_, bd)| d > bd) {
            best = Some((g, d));
        }
        if d >= spec.min_start_goal_m {
            break;
        }
    }
    let (goal, _) = best.ok_or("no goal connected to the start")?;
    Ok((start, goal))
}

/// Whether a disc of `robot_radius_m` can go from `start` to `goal` among the walls and
/// the objects' floor footprints.
fn connected(
    plan: &Plan,
    objects: &[Object],
    start: [f64; 2],
    goal: [f64; 2],
    robot_radius_m: f64,
) -> bool {
    let mut occupancy = Occupancy::of(plan, WALL_HALF_M);
    for f in objects.iter().flat_map(|o| &o.floor) {
        occupancy.mark(f);
    }
    let free: Vec<bool> = occupancy
        .dilated(robot_radius_m + CELL_M)
        .iter()
        .map(|b| !b)
        .collect();
    let (Some(s), Some(g)) = (occupancy.cell_of(start), occupancy.cell_of(goal)) else {
        return false;
    };
    occupancy.reachable(&free, s)[g.1 * occupancy.nx + g.0]
}

fn overlaps(a: &Footprint, b: &Footprint) -> bool {
    let centre = |f: &Footprint| match f {
        Footprint::Disc { centre, .. } | Footprint::Rect { centre, .. } => *centre,
    };
    let reach = |f: &Footprint| match f {
        Footprint::Disc { radius, .. } => *radius,
        Footprint::Rect { half, .. } => half[0].hypot(half[1]),
    };
    // Conservative: the footprints' enclosing discs.
    let (ca, cb) = (centre(a), centre(b));
    (ca[0] - cb[0]).hypot(ca[1] - cb[1]) < reach(a) + reach(b)
}

/// A placed object: its parts, the area it takes up (for placement) and what of it stands
/// on the floor (for the path check; a table's legs, not its top).
struct Object {
    parts: Vec<ObstacleSpec>,
    extent: Vec<Footprint>,
    floor: Vec<Footprint>,
}

/// The looks of one world.
struct Materials {
    floor: Appearance,
    wall: Appearance,
    similar_probability: f64,
}

impl Materials {
    fn draw(spec: &RoomsSpec, rng: &mut ChaCha8Rng) -> Self {
        let floor = any_look(rng, &TextureKind::ALL, 0.6, [0.1, 0.95]);
        let wall_textures = [
            TextureKind::Wall,
            TextureKind::Plain,
            TextureKind::Checkerboard,
            TextureKind::Wood,
            TextureKind::FloorTiles,
            TextureKind::Carpet,
        ];
        let wall = any_look(rng, &wall_textures, 0.5, [0.25, 0.95]);
        Self {
            floor,
            wall,
            similar_probability: spec.similar_colour_probability,
        }
    }

    /// An obstacle's look: close to the floor's with the spec's probability, else any.
    fn obstacle(&self, rng: &mut ChaCha8Rng) -> Appearance {
        if rng.random::<f64>() < self.similar_probability {
            let mut look = self.floor;
            look.color = colour::near(rng, self.floor.color, 0.08);
            look.secondary_color = colour::near(rng, self.floor.secondary_color, 0.08);
            if rng.random::<bool>() {
                look.texture = *TextureKind::ALL.choose(rng).unwrap_or(&TextureKind::Plain);
            }
            look
        } else {
            any_look(rng, &TextureKind::ALL, 1.0, [0.05, 1.0])
        }
    }
}

/// A look with a texture from `textures` at a log-uniform scale of 5 cm to 1.5 m.
fn any_look(
    rng: &mut ChaCha8Rng,
    textures: &[TextureKind],
    max_saturation: f64,
    value: [f64; 2],
) -> Appearance {
    let color = colour::any(rng, max_saturation, value);
    let secondary_color = if rng.random::<bool>() {
        colour::shade(color, rng.random_range(0.5..=0.9))
    } else {
        colour::any(rng, max_saturation, value)
    };
    Appearance {
        color,
        secondary_color,
        texture: *textures.choose(rng).unwrap_or(&TextureKind::Plain),
        texture_scale_m: (0.05f64.ln() + rng.random::<f64>() * (1.5f64 / 0.05).ln()).exp() as f32,
        specular: rng.random_range(0.0..=0.3) as f32,
    }
}

fn part(
    name: String,
    shape: ShapeSpec,
    position_m: [f64; 3],
    rpy_deg: [f64; 3],
    appearance: Appearance,
) -> ObstacleSpec {
    ObstacleSpec {
        name,
        shape,
        position_m,
        rpy_deg,
        appearance,
        class: SemanticClass::Obstacle,
        friction: 0.8,
        motion: None,
    }
}

/// Obstacle `k` of the library at `p`.
fn draw_object(
    spec: &RoomsSpec,
    k: usize,
    p: [f64; 2],
    rng: &mut ChaCha8Rng,
    materials: &Materials,
    look_rng: &mut ChaCha8Rng,
) -> Object {
    let mut kinds = vec!["box", "box", "cylinder", "cylinder", "ball", "capsule"];
    if spec.poles {
        kinds.push("pole");
    }
    if spec.steps {
        kinds.push("step");
    }
    if spec.furniture {
        kinds.extend(["table", "chair"]);
    }
    if !spec.meshes.is_empty() {
        kinds.push("mesh");
    }
    let kind = *kinds.choose(rng).unwrap_or(&"box");
    let yaw = rng.random_range(0.0..TAU);
    let look = materials.obstacle(look_rng);
    let name = format!("{kind}{k}");
    let single = |shape: ShapeSpec, z: f64, rpy: [f64; 3], footprint: Footprint| Object {
        parts: vec![part(name.clone(), shape, [p[0], p[1], z], rpy, look)],
        extent: vec![footprint.clone()],
        floor: vec![footprint],
    };
    match kind {
        "box" | "step" => {
            let (lo, hi, hz) = if kind == "step" {
                (0.15, 0.5, rng.random_range(0.0075..=0.02))
            } else {
                (0.05, 0.3, rng.random_range(0.05..=0.4))
            };
            let half = [rng.random_range(lo..=hi), rng.random_range(lo..=hi)];
            single(
                ShapeSpec::Box {
                    half_extents_m: [half[0], half[1], hz],
                },
                hz,
                [0.0, 0.0, yaw.to_degrees()],
                Footprint::Rect {
                    centre: p,
                    half,
                    yaw,
                },
            )
        }
        "cylinder" | "pole" => {
            let (radius_m, half_height_m) = if kind == "pole" {
                (rng.random_range(0.01..=0.025), rng.random_range(0.3..=0.7))
            } else {
                (rng.random_range(0.04..=0.25), rng.random_range(0.05..=0.4))
            };
            single(
                ShapeSpec::Cylinder {
                    radius_m,
                    half_height_m,
                },
                half_height_m,
                [0.0; 3],
                Footprint::Disc {
                    centre: p,
                    radius: radius_m,
                },
            )
        }
        "ball" => {
            let radius_m = rng.random_range(0.05..=0.25);
            single(
                ShapeSpec::Ball { radius_m },
                radius_m,
                [0.0; 3],
                Footprint::Disc {
                    centre: p,
                    radius: radius_m,
                },
            )
        }
        "capsule" => {
            let (radius_m, half_height_m) =
                (rng.random_range(0.04..=0.15), rng.random_range(0.05..=0.3));
            let shape = ShapeSpec::Capsule {
                radius_m,
                half_height_m,
            };
            if rng.random::<bool>() {
                single(
                    shape,
                    half_height_m + radius_m,
                    [0.0; 3],
                    Footprint::Disc {
                        centre: p,
                        radius: radius_m,
                    },
                )
            } else {
                // Lying on its side along its yaw.
                single(
                    shape,
                    radius_m,
                    [90.0, 0.0, (yaw - FRAC_PI_2).to_degrees()],
                    Footprint::Rect {
                        centre: p,
                        half: [half_height_m + radius_m, radius_m],
                        yaw,
                    },
                )
            }
        }
        "mesh" => {
            let path = spec.meshes.choose(rng).cloned().unwrap_or_default();
            let scale = rng.random_range(0.2..=0.5);
            single(
                ShapeSpec::Mesh {
                    path,
                    scale,
                    convex: true,
                },
                0.0,
                [0.0, 0.0, yaw.to_degrees()],
                Footprint::Disc {
                    centre: p,
                    radius: 0.5 * scale * 2f64.sqrt(),
                },
            )
        }
        _ => furniture(kind == "chair", &name, p, yaw, rng, look),
    }
}

/// A table (top on four legs) or a chair (seat on four legs, with a back).
fn furniture(
    chair: bool,
    name: &str,
    p: [f64; 2],
    yaw: f64,
    rng: &mut ChaCha8Rng,
    look: Appearance,
) -> Object {
    let (half, height, leg_r) = if chair {
        let h = rng.random_range(0.18..=0.25);
        (
            [h, h],
            rng.random_range(0.4..=0.48),
            rng.random_range(0.01..=0.02),
        )
    } else {
        (
            [rng.random_range(0.3..=0.6), rng.random_range(0.25..=0.45)],
            rng.random_range(0.4..=0.75),
            rng.random_range(0.015..=0.03),
        )
    };
    let thickness = rng.random_range(0.02..=0.04);
    let (s, c) = yaw.sin_cos();
    let at = |u: f64, v: f64| [p[0] + c * u - s * v, p[1] + s * u + c * v];
    let rpy = [0.0, 0.0, yaw.to_degrees()];
    let mut parts = vec![part(
        format!("{name}_top"),
        ShapeSpec::Box {
            half_extents_m: [half[0], half[1], 0.5 * thickness],
        },
        [p[0], p[1], height - 0.5 * thickness],
        rpy,
        look,
    )];
    let mut floor = Vec::new();
    let leg_half = 0.5 * (height - thickness);
    for (i, (su, sv)) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
        .into_iter()
        .enumerate()
    {
        let q = at(su * (half[0] - leg_r - 0.02), sv * (half[1] - leg_r - 0.02));
        parts.push(part(
            format!("{name}_leg{i}"),
            ShapeSpec::Cylinder {
                radius_m: leg_r,
                half_height_m: leg_half,
            },
            [q[0], q[1], leg_half],
            [0.0; 3],
            look,
        ));
        floor.push(Footprint::Disc {
            centre: q,
            radius: leg_r,
        });
    }
    if chair {
        let back_height = rng.random_range(0.3..=0.45);
        let q = at(-half[0] + 0.5 * thickness, 0.0);
        parts.push(part(
            format!("{name}_back"),
            ShapeSpec::Box {
                half_extents_m: [0.5 * thickness, half[1], 0.5 * back_height],
            },
            [q[0], q[1], height + 0.5 * back_height],
            rpy,
            look,
        ));
    }
    Object {
        parts,
        extent: vec![Footprint::Rect {
            centre: p,
            half,
            yaw,
        }],
        floor,
    }
}

/// A rug or decal: a 3 mm slab of class `Floor`.
fn rug(k: usize, plan: &Plan, rng: &mut ChaCha8Rng, materials: &Materials) -> ObstacleSpec {
    let p = random_point(plan, rng);
    let half = [rng.random_range(0.2..=1.0), rng.random_range(0.2..=0.8)];
    let mut look = any_look(rng, &TextureKind::ALL, 0.8, [0.1, 0.95]);
    if rng.random::<f64>() < 0.3 {
        look.color = colour::near(rng, materials.floor.color, 0.15);
    }
    ObstacleSpec {
        name: format!("rug{k}"),
        shape: ShapeSpec::Box {
            half_extents_m: [half[0], half[1], 0.0015],
        },
        position_m: [p[0], p[1], 0.0015],
        rpy_deg: [0.0, 0.0, rng.random_range(0.0..180.0)],
        appearance: look,
        class: SemanticClass::Floor,
        friction: 0.8,
        motion: None,
    }
}

/// `count` directional lights from above (35-80 degrees below the horizon), each of a
/// black body's colour at a temperature in `kelvin` and an intensity in `intensity`, and
/// an ambient level in `ambient` tinted 30 % towards the first light's colour.
pub(super) fn lights(
    count: [usize; 2],
    kelvin: [f64; 2],
    intensity: [f64; 2],
    ambient: [f64; 2],
    rng: &mut ChaCha8Rng,
) -> LightsSpec {
    let n = rng.random_range(count[0]..=count[1]);
    let directional: Vec<DirectionalLightSpec> = (0..n)
        .map(|_| {
            let azimuth = rng.random_range(0.0..TAU);
            let elevation = rng.random_range(35.0f64..=80.0).to_radians();
            DirectionalLightSpec {
                direction: [
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    -elevation.sin(),
                ],
                color: colour::blackbody(rng.random_range(kelvin[0]..=kelvin[1])),
                intensity: rng.random_range(intensity[0]..=intensity[1]) as f32,
            }
        })
        .collect();
    let level = rng.random_range(ambient[0]..=ambient[1]);
    let tint = directional
        .first()
        .map_or([1.0; 3], |l| l.color)
        .map(|c| (level * (0.7 + 0.3 * f64::from(c))) as f32);
    LightsSpec {
        ambient: tint,
        directional,
    }
}

/// The robot at `start` facing a random way, its goal at `goal`, its camera jittered.
fn place_robot(
    spec: &RoomsSpec,
    scenario: &mut Scenario,
    index: usize,
    start: [f64; 2],
    goal: [f64; 2],
    seed: u64,
) {
    let mut rng = stream(seed, "generator/robot");
    let robot = &mut scenario.robots[index];
    robot.start.position_m = start;
    robot.start.yaw_deg = rng.random_range(-180.0..180.0);
    robot.start.along_road_m = None;
    let radius_m = robot.task.goal.as_ref().map_or(0.15, |g| g.radius_m);
    robot.task.goal = Some(GoalSpec {
        position_m: goal,
        radius_m,
    });
    let mut rng = stream(seed, "generator/camera");
    if let Some(cam) = robot.sensors.camera.as_mut() {
        jitter_camera(&spec.camera, cam, &mut rng);
    }
}

/// `cam` with `j` applied: mount height, tilt and field of view moved, sensor effects
/// drawn.
pub(super) fn jitter_camera(j: &CameraJitter, cam: &mut CameraSpec, rng: &mut ChaCha8Rng) {
    let mut pm = |x: f64| {
        if x > 0.0 {
            rng.random_range(-x..=x)
        } else {
            0.0
        }
    };
    cam.mount_position_m[2] += pm(j.mount_height_m);
    cam.tilt_down_deg = (cam.tilt_down_deg + pm(j.tilt_deg)).clamp(-90.0, 90.0);
    cam.fov_deg = (cam.fov_deg + pm(j.fov_deg)).clamp(1.0, 179.0);
    let mut draw = |r: [f64; 2]| rng.random_range(r[0]..=r[1]);
    cam.noise_std = draw(j.noise_std);
    cam.blur_sigma_px = draw(j.blur_sigma_px);
    cam.exposure = draw(j.exposure);
    cam.brightness = draw(j.brightness);
}
