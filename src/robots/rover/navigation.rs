//! The mobile robot's camera pipeline (binary-segnet-mobile-robot.txt Section 4.4,
//! irdc-net-mobile-robot.txt Sections 4.2-4.3):
//!
//! floor mask -> morphological closing -> bird's-eye view through the ground homography ->
//! world occupancy grid -> inflated safety-cost grid -> A* with a safety cost -> pruning
//! and smoothing -> adaptive DWA -> velocity command.
//!
//! Stages and rates: mapping runs with every camera frame (perceive), A* at the planner
//! rate and whenever DWA reports the way blocked (plan), DWA at the controller rate
//! (control). Localisation is not simulated: frames are fused into the world grid with the
//! ground-truth pose.
//!
//! State and scratch: what changes (the grid, its version, the path, DWA's progress, the
//! steering meter) lives in [`NavState`], inside the run state. The cost grid is a pure
//! function of the grid, recomputed whenever the grid's version moved on, so it lives with
//! the planners' buffers in [`NavScratch`], which is rebuilt rather than snapshotted.

use nalgebra::{Isometry3, Point2, Translation3};
use roboloop_control::{
    AStarPlanner, CostGrid, DwaInput, DwaPlanner, DwaState, GridMap, Path, PathSmoother, Pose2,
    SteeringMeter, VelocityCommand,
};
use roboloop_perception::visual_odometry::{MotionParams, OrbExtractor, OrbParams};
use roboloop_perception::{
    BevGrid, BevProjector, BevSpec, CellObservation, Components, Connectivity, Homography, Mask,
    Morphology, ObstacleMode, StructuringElement, analytic_ground_homography,
};
use roboloop_sim::scene_view::robot_from_camera;
use serde::{Deserialize, Serialize};

use super::{NavigationModel, RoverModel};
use crate::error::Error;

/// What changes during a run of the pipeline.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NavState {
    /// The world occupancy grid.
    pub map: GridMap,
    /// Frames fused into `map` so far; the cost grid is recomputed when it changes.
    pub map_version: u64,
    /// The current global path (empty before the first plan).
    pub path: Path,
    /// DWA's progress along `path`.
    pub dwa: DwaState,
    /// A replan is due (DWA found the way blocked, or the path is empty).
    pub replan: bool,
    /// Number of global plans made.
    pub plans: u64,
    /// Plans that found no path.
    pub failed_plans: u64,
    /// When the plans began to find no path (seconds of simulated time), if the last did.
    #[serde(default)]
    pub no_path_since_secs: Option<f64>,
    /// Times the map forgot its obstacles (`clear_map_after_secs`).
    #[serde(default)]
    pub map_clears: u64,
    /// Steering-angle changes per control step: the heading psi_k - psi_(k-1).
    pub steering: SteeringMeter,
    /// Commanded steering per control step: angular velocity times the control period.
    pub command_steering: SteeringMeter,
}

impl NavState {
    /// An empty map covering the ground.
    pub fn new(nav: &NavigationModel) -> Result<Self, Error> {
        let mut map = GridMap::new(
            nav.map_origin_m,
            nav.tuning.map_resolution_m,
            nav.map_cells[0],
            nav.map_cells[1],
        )
        .map_err(|e| Error::Unsupported(format!("navigation map: {e}")))?;
        map.params = nav.tuning.occupancy.clone();
        Ok(Self {
            map,
            map_version: 0,
            path: Path::default(),
            dwa: DwaState::default(),
            replan: true,
            plans: 0,
            failed_plans: 0,
            no_path_since_secs: None,
            map_clears: 0,
            steering: SteeringMeter::default(),
            command_steering: SteeringMeter::default(),
        })
    }
}

/// One cell of the bird's-eye view: see [`NavScratch::view_cells`].
#[derive(Clone, Copy)]
struct ViewCell {
    centre_m: [f64; 2],
    free: f32,
    occupied: Option<f32>,
}

/// The planners' buffers and the cost grid: no simulation state.
pub struct NavScratch {
    /// The visual odometry's feature extractor.
    pub orb: OrbExtractor,
    /// The visual odometry's motion fit.
    pub motion: MotionParams,
    /// The ground homography in use: the robot's floor frame to pixels.
    pub ground_to_pixel: Homography,
    /// Its inverse, pixels to the robot's floor frame.
    pub ground_from_pixel: Homography,
    projector: BevProjector,
    bev: BevGrid,
    /// Per view cell (row-major, like `bev.cells`): its centre in the robot's floor frame,
    /// the occupancy floor seen there gives it, and the occupancy an obstacle boundary
    /// seen there gives it (`None` beyond `obstacle_range_m`), both by its range from the
    /// camera (pose-independent, so computed once).
    view_cells: Vec<ViewCell>,
    morphology: Morphology,
    closed: Mask,
    /// The closed mask's obstacle pixels, and their components (`mask_fill_holes_px`).
    obstacle_pixels: Mask,
    components: Components,
    observation: Vec<f32>,
    touched: Vec<usize>,
    costs: CostGrid,
    costs_version: Option<u64>,
    raw_path: Path,
    pruned_path: Path,
    /// A replan's smoothed path, before [`plan`] decides whether it replaces the current.
    candidate: Path,
    astar: AStarPlanner,
    smoother: PathSmoother,
    dwa: DwaPlanner,
}

/// The ground homography of a robot's camera: ground-plane points in the robot's floor
/// frame (x forward, y left, z = 0 on the floor) to pixels, `H = K [r1 r2 t]`.
pub fn ground_homography(robot: &RoverModel) -> Result<Homography, Error> {
    let camera = robot
        .camera
        .as_ref()
        .ok_or_else(|| Error::Unsupported(format!("robot '{}' has no camera", robot.name)))?;
    let spec = &camera.spec;
    let k = roboloop_perception::Intrinsics::from_fov(
        spec.width_px,
        spec.height_px,
        spec.fov_deg.to_radians(),
    )?;
    let floor_from_robot = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, robot.params.chassis_height_m()),
        nalgebra::UnitQuaternion::identity(),
    );
    let floor_from_camera = floor_from_robot
        * robot_from_camera(spec.mount_position_m, spec.tilt_down_deg.to_radians());
    Ok(analytic_ground_homography(
        &k.k_matrix(),
        &floor_from_camera.inverse(),
    )?)
}

/// The bird's-eye projector of `robot`'s camera through ground homography `h`.
fn projector(
    spec: BevSpec,
    robot: &RoverModel,
    nav: &NavigationModel,
    h: &Homography,
) -> Result<BevProjector, Error> {
    let camera = robot
        .camera
        .as_ref()
        .ok_or_else(|| Error::Unsupported(format!("robot '{}' has no camera", robot.name)))?;
    Ok(
        BevProjector::new(spec, camera.spec.width_px, camera.spec.height_px, h)?
            .with_overhang_m(nav.tuning.obstacle_overhang_m)?,
    )
}

impl NavScratch {
    /// Buffers for one robot.
    pub fn new(robot: &RoverModel, nav: &NavigationModel, state: &NavState) -> Result<Self, Error> {
        let camera = robot
            .camera
            .as_ref()
            .ok_or_else(|| Error::Unsupported(format!("robot '{}' has no camera", robot.name)))?;
        let cells = (nav.tuning.view_range_m / nav.tuning.map_resolution_m).ceil() as u32;
        let spec = BevSpec {
            cells_x: cells,
            cells_y: 2 * cells,
            cell_m: nav.tuning.map_resolution_m,
            origin_m: Point2::new(0.0, -(cells as f64) * nav.tuning.map_resolution_m),
            max_range_m: nav.tuning.view_range_m,
            obstacles: ObstacleMode::NearestBoundary,
            viewpoint_m: Point2::new(
                camera.spec.mount_position_m[0],
                camera.spec.mount_position_m[1],
            ),
        };
        let h = ground_homography(robot)?;
        let projector = projector(spec, robot, nav, &h)?;
        let ground_from_pixel = h.inverse()?;
        let bev = projector.new_grid();
        let view_cells = (0..spec.cells_y)
            .flat_map(|iy| (0..spec.cells_x).map(move |ix| (ix, iy)))
            .map(|(ix, iy)| {
                let c = spec.cell_center(ix, iy);
                let range = (c - spec.viewpoint_m).norm();
                let t = &nav.tuning;
                let occupied = if range <= t.confident_range_m {
                    Some(t.occupied_probability)
                } else if range <= t.obstacle_range_m {
                    Some(t.far_occupied_probability)
                } else {
                    None
                };
                let free = match t.near_free {
                    Some(near) if range <= near.range_m => near.probability,
                    _ => t.free_probability,
                };
                ViewCell {
                    centre_m: [c.x, c.y],
                    free,
                    occupied,
                }
            })
            .collect();
        Ok(Self {
            projector,
            bev,
            view_cells,
            morphology: Morphology::new(),
            closed: Mask::default(),
            obstacle_pixels: Mask::default(),
            components: Components::new(),
            observation: vec![0.5; state.map.geometry().len()],
            touched: Vec::new(),
            // DWA compares clearances only below its horizon; two cells more cover the
            // clearance interpolation (see `CostGrid::with_distance_horizon`).
            costs: CostGrid::with_distance_horizon(
                *state.map.geometry(),
                nav.tuning.dwa.clearance_horizon_m() + 2.0 * state.map.geometry().resolution_m,
            ),
            costs_version: None,
            raw_path: Path::default(),
            pruned_path: Path::default(),
            candidate: Path::default(),
            astar: AStarPlanner::new(nav.tuning.astar.clone()),
            smoother: PathSmoother::new(nav.tuning.smoothing.clone()),
            dwa: DwaPlanner::new(nav.tuning.dwa.clone()),
            orb: OrbExtractor::new(OrbParams::default()),
            motion: MotionParams::default(),
            ground_from_pixel,
            ground_to_pixel: h,
        })
    }

    /// Projects the bird's-eye view through `h` (ground metres -> pixels) from now on:
    /// the calibrated homography, in place of the analytic one `new` starts with.
    pub fn set_homography(
        &mut self,
        robot: &RoverModel,
        nav: &NavigationModel,
        h: &Homography,
    ) -> Result<(), Error> {
        self.projector = projector(*self.projector.spec(), robot, nav, h)?;
        self.ground_from_pixel = h.inverse()?;
        self.ground_to_pixel = *h;
        Ok(())
    }

    fn refresh_costs(&mut self, nav: &NavigationModel, state: &NavState) {
        if self.costs_version != Some(state.map_version) {
            self.costs.update(&state.map, &nav.tuning.inflation);
            self.costs_version = Some(state.map_version);
        }
    }
}

/// Perceive: closes the floor mask, projects it to the bird's-eye view and fuses it into
/// the world grid at the robot's pose.
pub fn map_frame(
    nav: &NavigationModel,
    state: &mut NavState,
    scratch: &mut NavScratch,
    floor: &Mask,
    pose: Pose2,
) -> Result<(), Error> {
    let s = scratch;
    let element = StructuringElement::Disc {
        radius: nav.tuning.mask_closing_px,
    };
    s.morphology.close(floor, element, &mut s.closed)?;
    let speck = nav.tuning.mask_fill_holes_px;
    if speck > 0 {
        let obstacles = &mut s.obstacle_pixels;
        obstacles.resize(s.closed.width, s.closed.height);
        for (o, &f) in obstacles.data.iter_mut().zip(&s.closed.data) {
            *o = u8::from(f == 0);
        }
        s.components.label(obstacles, Connectivity::Eight)?;
        let c = &s.components;
        for (f, &l) in s.closed.data.iter_mut().zip(&c.labels) {
            if l != 0 && c.area(l).is_some_and(|a| a < speck) {
                *f = 1;
            }
        }
    }
    s.projector.project(&s.closed, &mut s.bev)?;
    for &i in &s.touched {
        s.observation[i] = 0.5;
    }
    s.touched.clear();
    let (sin, cos) = pose.yaw.sin_cos();
    // Only cells the camera can see hold anything but `Unknown`; in increasing order, as
    // a walk over the whole grid would meet them.
    for &i in s.projector.visible_cells() {
        let (seen, view) = (s.bev.cells[i as usize], s.view_cells[i as usize]);
        let p = match (seen, view.occupied) {
            (CellObservation::Free, _) => view.free,
            (CellObservation::Obstacle, Some(p)) => p,
            _ => continue,
        };
        let c = view.centre_m;
        let world = [
            pose.x + cos * c[0] - sin * c[1],
            pose.y + sin * c[0] + cos * c[1],
        ];
        if let Some(cell) = state.map.world_to_cell(world) {
            let index = state.map.geometry().index(cell);
            let o = &mut s.observation[index];
            if *o == 0.5 {
                s.touched.push(index);
                *o = p;
            } else {
                // Several view cells land in one map cell: an obstacle wins.
                *o = o.max(p);
            }
        }
    }
    state
        .map
        .fuse_observation_at(&s.touched, &s.observation)
        .map_err(|e| Error::Unsupported(format!("map fusion: {e}")))?;
    if let Some(retain) = nav.unseen_retain {
        // A cell is in view when this frame observed it (its observation is not 0.5).
        let observation = &s.observation;
        state.map.decay_unseen(retain, |i| observation[i] != 0.5);
    }
    state.map_version += 1;
    Ok(())
}

/// Plan: A* on the safety-cost grid from the robot to the goal region (the disc of
/// `goal_radius_m` around `goal_m`), then pruning and smoothing. Keeps the old path when no
/// path is found.
///
/// The path ends in the goal's cell, or, when an obstacle's inflation covers that cell,
/// in the traversable cell nearest the goal within `goal_radius_m - goal_reached_m` of it:
/// a robot that stops within DWA's `goal_reached_m` of that end is inside the region.
/// Without that tolerance a goal near a wall is lost whenever the mask puts the wall's
/// foot a few centimetres closer, and the robot crawls along its last path replanning at
/// every step.
///
/// With `clear_map_after_secs`, a plan that finds no path when none has been found for
/// that long (by `now_secs`, simulated time) makes the map forget its obstacles first.
pub fn plan(
    nav: &NavigationModel,
    goal_m: [f64; 2],
    goal_radius_m: f64,
    state: &mut NavState,
    scratch: &mut NavScratch,
    pose: Pose2,
    now_secs: f64,
) {
    scratch.refresh_costs(nav, state);
    state.plans += 1;
    let s = scratch;
    let tolerance_m = (goal_radius_m - nav.tuning.dwa.goal_reached_m).max(0.0);
    if s.astar.plan_to_region_into(
        &s.costs,
        [pose.x, pose.y],
        goal_m,
        tolerance_m,
        &mut s.raw_path,
    ) {
        s.smoother
            .prune_into(&s.costs, &s.raw_path, &mut s.pruned_path);
        s.smoother
            .smooth_into(&s.costs, &s.pruned_path, &mut s.candidate);
        // A periodic replan keeps the current path unless the new one is cheaper by more
        // than the hysteresis; a replan DWA asked for (the way blocked) always takes it.
        let h = nav.tuning.replan_hysteresis;
        let w = nav.tuning.astar.safety_weight;
        let at = [pose.x, pose.y];
        let keep = !state.replan
            && h > 0.0
            && match (
                state.path.remaining_cost(&s.costs, at, w),
                s.candidate.remaining_cost(&s.costs, at, w),
            ) {
                (Some(old), Some(new)) => old <= new * (1.0 + h),
                _ => false,
            };
        if !keep {
            std::mem::swap(&mut state.path, &mut s.candidate);
            state.dwa = DwaState::default();
        }
        state.replan = false;
        state.no_path_since_secs = None;
    } else {
        state.failed_plans += 1;
        let since = *state.no_path_since_secs.get_or_insert(now_secs);
        if let Some(after) = nav.tuning.clear_map_after_secs
            && now_secs - since >= after
        {
            state.map.forget_obstacles();
            state.map_version += 1;
            state.map_clears += 1;
            state.no_path_since_secs = Some(now_secs);
        }
    }
}

/// Control: one DWA step along the path. Asks for a replan when the way is blocked.
pub fn control(
    nav: &NavigationModel,
    state: &mut NavState,
    scratch: &mut NavScratch,
    pose: Pose2,
    velocity: VelocityCommand,
) -> VelocityCommand {
    scratch.refresh_costs(nav, state);
    state.steering.push_heading(pose.yaw);
    let period = nav.tuning.dwa.control_period_secs;
    if state.path.points_m.len() < 2 {
        state.replan = true;
        state.command_steering.push_change(0.0);
        return VelocityCommand::default();
    }
    let out = scratch.dwa.step(
        &mut state.dwa,
        &DwaInput {
            pose,
            velocity,
            path: &state.path,
            costs: &scratch.costs,
        },
    );
    if out.blocked {
        state.replan = true;
    }
    state
        .command_steering
        .push_change(out.command.angular_radps * period);
    out.command
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robots::rover::Controller;

    /// `mr_scenario2.ron`'s rover and navigation, with `edit` applied to its tuning.
    fn rover(edit: impl Fn(&mut NavigationModel)) -> RoverModel {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/mr_scenario2.ron");
        let scenario = crate::scenario::load(&path).expect("the shipped scenario loads");
        let model = crate::engine::model::compile(scenario, &path).expect("and compiles");
        let mut robot = model.robots[0]
            .as_rover()
            .expect("the first robot is the rover")
            .clone();
        if let Controller::Navigation(n) = &mut robot.controller {
            edit(n);
        }
        robot
    }

    /// Map cells that are obstacles after the listed frames, the robot standing still at
    /// its start: per entry, `(ahead_m, frames)` frames of a floor mask whose floor ends
    /// `ahead_m` in front of the camera's foot (everything above that image row non-floor;
    /// an infinite distance: floor everywhere).
    fn obstacles_after_frames(robot: &RoverModel, frames: &[(f64, usize)]) -> usize {
        let Controller::Navigation(nav) = &robot.controller else {
            panic!("the rover navigates");
        };
        let mut state = NavState::new(nav).expect("map");
        let mut scratch = NavScratch::new(robot, nav, &state).expect("scratch");
        let camera = &robot.camera.as_ref().expect("camera").spec;
        let (w, h) = (camera.width_px, camera.height_px);
        let foot = camera.mount_position_m[0];
        for &(ahead_m, count) in frames {
            let row = if ahead_m.is_finite() {
                ground_homography(robot)
                    .expect("homography")
                    .apply(&Point2::new(foot + ahead_m, 0.0))
                    .expect("in front")
                    .y
            } else {
                f64::NEG_INFINITY
            };
            let mut mask = Mask::new(w, h);
            for (i, m) in mask.data.iter_mut().enumerate() {
                *m = u8::from((i / w as usize) as f64 >= row);
            }
            for _ in 0..count {
                map_frame(nav, &mut state, &mut scratch, &mask, robot.start).expect("fuses");
            }
        }
        let geometry = *state.map.geometry();
        (0..geometry.len())
            .filter(|&i| state.map.is_occupied(geometry.cell(i)))
            .count()
    }

    /// [`obstacles_after_frames`] with `frames` frames of one mask.
    fn obstacles_after(robot: &RoverModel, ahead_m: f64, frames: usize) -> usize {
        obstacles_after_frames(robot, &[(ahead_m, frames)])
    }

    #[test]
    fn a_periodic_replan_keeps_a_path_within_the_hysteresis() {
        // On an empty map the straight path to the goal is 2.45 m; the current path bends
        // through (0, 0.3): 2.52 m, 3 % dearer.
        let detour = vec![[-1.25, 0.0], [0.0, 0.3], [1.2, 0.0]];
        let after = |hysteresis: f64, blocked: bool| {
            let robot = rover(|n| n.tuning.replan_hysteresis = hysteresis);
            let Controller::Navigation(nav) = &robot.controller else {
                panic!("the rover navigates");
            };
            let mut state = NavState::new(nav).expect("map");
            let mut scratch = NavScratch::new(&robot, nav, &state).expect("scratch");
            state.path.points_m = detour.clone();
            state.replan = blocked;
            plan(
                nav,
                [1.2, 0.0],
                0.0,
                &mut state,
                &mut scratch,
                robot.start,
                0.0,
            );
            assert!(!state.replan);
            state.path.points_m
        };
        assert_eq!(after(0.25, false), detour, "kept: within 25 %");
        assert_ne!(after(0.02, false), detour, "replaced: more than 2 % dearer");
        assert_ne!(
            after(0.25, true),
            detour,
            "replaced: DWA found the way blocked"
        );
        assert_ne!(after(0.0, false), detour, "replaced: no hysteresis");
    }

    #[test]
    fn a_far_boundary_needs_two_frames_and_a_near_one_needs_one() {
        let defaults = rover(|_| {});
        // 0.9 m ahead: every boundary cell beyond `confident_range_m` (0.6 m).
        assert_eq!(obstacles_after(&defaults, 0.9, 1), 0, "one far frame");
        let far = obstacles_after(&defaults, 0.9, 2);
        assert!(far > 20, "two far frames mark the boundary: {far} cells");
        // 0.4 m ahead: the boundary's middle lies within it.
        let near = obstacles_after(&defaults, 0.4, 1);
        assert!(near > 10, "one near frame marks the boundary: {near} cells");
        // Far hits as strong as near ones: one frame is enough.
        let strong = rover(|n| n.tuning.far_occupied_probability = n.tuning.occupied_probability);
        let one = obstacles_after(&strong, 0.9, 1);
        assert!(one > 20, "one frame at full strength: {one} cells");
    }

    #[test]
    fn floor_erases_a_sure_obstacle_by_the_frames_the_tuning_says() {
        // A boundary 0.3 m ahead seen five times (its cells at the upper clamp), then
        // floor everywhere.
        let after = |robot: &RoverModel, floor_frames: usize| {
            obstacles_after_frames(robot, &[(0.3, 5), (f64::INFINITY, floor_frames)])
        };
        let defaults = rover(|_| {});
        assert!(after(&defaults, 0) > 10, "the boundary is mapped");
        assert!(after(&defaults, 4) > 10, "four floor frames leave it");
        assert_eq!(after(&defaults, 5), 0, "five erase it");
        // Close floor adds nothing: the boundary stays.
        let near = rover(|n| {
            n.tuning.near_free = Some(crate::scenario::NearFree {
                range_m: 0.4,
                probability: 0.5,
            })
        });
        assert!(after(&near, 50) > 10, "close floor leaves it");
        // A higher upper clamp takes more frames of floor.
        let sure = rover(|n| n.tuning.occupancy.max_log_odds = 7.0);
        assert!(after(&sure, 8) > 10, "eight floor frames leave it");
        assert_eq!(after(&sure, 11), 0, "eleven erase it");
    }

    #[test]
    fn a_map_with_no_way_to_the_goal_forgets_its_obstacles_after_the_recovery_time() {
        let run = |after: Option<f64>| {
            let robot = rover(|n| n.tuning.clear_map_after_secs = after);
            let Controller::Navigation(nav) = &robot.controller else {
                panic!("the rover navigates");
            };
            let mut state = NavState::new(nav).expect("map");
            let mut scratch = NavScratch::new(&robot, nav, &state).expect("scratch");
            // A wall across the whole map between the robot and the goal.
            let [x0, y0] = nav.map_origin_m;
            let span = nav.map_cells[1] as f64 * nav.tuning.map_resolution_m;
            state.map.set_obstacle_rect_m([0.0, y0], [0.1, y0 + span]);
            let (start, goal) = (robot.start, [1.2, 0.0]);
            assert!(
                start.x < 0.0 && x0 < start.x,
                "the robot is west of the wall"
            );
            let mut found = Vec::new();
            for t in [0.0, 2.0, 4.9, 5.0, 5.5] {
                let failed = state.failed_plans;
                plan(nav, goal, 0.0, &mut state, &mut scratch, start, t);
                found.push(state.failed_plans == failed);
            }
            (found, state.map_clears)
        };
        assert_eq!(run(None), (vec![false; 5], 0), "without recovery it waits");
        assert_eq!(
            run(Some(5.0)),
            (vec![false, false, false, false, true], 1),
            "5 s without a path clear the map; the next plan finds one"
        );
    }

    #[test]
    fn speck_filling_keeps_a_thin_leg_that_the_closing_fills() {
        // Non-floor above row 40, a 2 px leg down to row 90, a 3 x 3 speck in the floor.
        let closed_after = |closing: u32, speck: u32| {
            let robot = rover(|n| {
                n.tuning.mask_closing_px = closing;
                n.tuning.mask_fill_holes_px = speck;
            });
            let Controller::Navigation(nav) = &robot.controller else {
                panic!("the rover navigates");
            };
            let mut state = NavState::new(nav).expect("map");
            let mut scratch = NavScratch::new(&robot, nav, &state).expect("scratch");
            let camera = &robot.camera.as_ref().expect("camera").spec;
            let mut mask = Mask::new(camera.width_px, camera.height_px);
            let w = camera.width_px as usize;
            for (i, m) in mask.data.iter_mut().enumerate() {
                let (x, y) = (i % w, i / w);
                let leg = (80..82).contains(&x) && y < 90;
                let speck = (30..33).contains(&x) && (100..103).contains(&y);
                *m = u8::from(y >= 40 && !leg && !speck);
            }
            map_frame(nav, &mut state, &mut scratch, &mask, robot.start).expect("fuses");
            let at = |x: usize, y: usize| scratch.closed.data[y * w + x];
            (at(81, 70), at(31, 101))
        };
        assert_eq!(
            closed_after(2, 0),
            (1, 1),
            "the closing fills the leg and the speck"
        );
        assert_eq!(
            closed_after(0, 30),
            (0, 1),
            "speck filling keeps the leg (one component with everything above row 40) and fills the 9 px speck"
        );
        assert_eq!(closed_after(0, 0), (0, 0), "neither: the mask as it is");
    }
}
