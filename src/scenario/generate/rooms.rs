//! Indoor rooms for the wheeled robot (`generator: Rooms(..)`): a floor plan, walls,
//! obstacles from a library, rugs, materials, lights, a jittered camera, and the robot's
//! start and goal with a collision-free path between them. The ranges are the fields of
//! [`RoomsSpec`]; `docs/generator.md` lists them with their defaults.

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::layout::{CELL_M, Footprint, Occupancy, Plan, Rect};
use super::library::{Object, draw_object, rug};
use super::looks::{CameraJitter, Materials, jitter_camera, lights};
use crate::rng::stream;
use crate::scenario::{
    ControllerSpec, GoalSpec, GroundSpec, ObstacleSpec, RobotKind, Scenario, WallSpec,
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
    let materials = Materials::draw(
        spec.similar_colour_probability,
        &mut stream(seed, "generator/materials"),
    );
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
    let mut objects = place_obstacles(spec, &plan, &mut occupancy, &keep_clear, &materials, seed);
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

/// Obstacles from the library at uniform points of the plan, each clear of the walls, of
/// the earlier ones and of `keep_clear` (40 tries, else left out), marked in `occupancy`.
fn place_obstacles(
    spec: &RoomsSpec,
    plan: &Plan,
    occupancy: &mut Occupancy,
    keep_clear: &[Footprint],
    materials: &Materials,
    seed: u64,
) -> Vec<Object> {
    let mut objects = Vec::new();
    let mut obstacle_rng = stream(seed, "generator/obstacles");
    let mut look_rng = stream(seed, "generator/obstacle_looks");
    let count = ((plan.area_m2()
        * obstacle_rng.random_range(spec.obstacles_per_m2[0]..=spec.obstacles_per_m2[1]))
    .round() as usize)
        .clamp(1, spec.max_obstacles.max(1));
    for k in 0..count {
        for _ in 0..40 {
            let p = random_point(plan, &mut obstacle_rng);
            let object = draw_object(spec, k, p, &mut obstacle_rng, materials, &mut look_rng);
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
    objects
}

fn check(spec: &RoomsSpec) -> Result<(), String> {
    let ordered = |name: &str, r: [f64; 2], lo: f64, hi: f64| {
        super::ordered_range(&format!("Rooms.{name}"), r, lo, hi)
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
pub(super) fn random_point(plan: &Plan, rng: &mut ChaCha8Rng) -> [f64; 2] {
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
