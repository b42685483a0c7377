//! The reference path a navigation run is compared with: A* on the true map.
//!
//! The world's obstacles and walls (at their t = 0 poses) are rasterised from exact parry
//! point distances at the navigation map's resolution, inflated by the robot's radius, and
//! searched with A* without a safety cost; the path is then pruned by line of sight.
//! `optimal_path_length_m` is its length up to the goal disc's rim (where the task ends):
//! the shortest collision-free way from the start into the goal that a disc of the robot's
//! size can take, up to the grid's resolution.

use nalgebra::Point3;
use roboloop_control::{AStarParams, AStarPlanner, GridMap, InflationParams, PathSmoother};
use roboloop_sim::{SemanticClass, SimWorld};

use super::{Controller, RoverModel};

/// The length of the shortest collision-free path for `robot` in `world`, or `None` when
/// the robot has no navigation map or no path exists.
pub fn optimal_path_length_m(world: &SimWorld, robot: &RoverModel) -> Option<f64> {
    let Controller::Navigation(nav) = &robot.controller else {
        return None;
    };
    let res = nav.tuning.map_resolution_m;
    let mut map = GridMap::new(nav.map_origin_m, res, nav.map_cells[0], nav.map_cells[1]).ok()?;
    let geometry = *map.geometry();
    // Probe just above the floor, where the robot's footprint is.
    let z = 0.05;
    let lo = geometry.cell_to_world(geometry.cell(0));
    let hi = geometry.cell_to_world(geometry.cell(geometry.len() - 1));
    let probe = world.clearance_probe(lo, hi, 0.5 * res, |t| {
        t.class != SemanticClass::Floor && t.robot.is_none()
    });
    for i in 0..geometry.len() {
        let cell = geometry.cell(i);
        let [x, y] = geometry.cell_to_world(cell);
        if probe.within(Point3::new(x, y, z), 0.5 * res) {
            map.set_obstacle(cell);
        }
    }
    let radius = nav.tuning.dwa.robot_radius_m;
    let costs = map.inflate(&InflationParams {
        robot_radius_m: radius,
        inflation_radius_m: radius + res,
        ..InflationParams::default()
    });
    let mut astar = AStarPlanner::new(AStarParams { safety_weight: 0.0 });
    let raw = astar.plan(&costs, [robot.start.x, robot.start.y], robot.goal_m)?;
    let mut smoother = PathSmoother::new(roboloop_control::SmoothingParams {
        safety_weight: 0.0,
        ..Default::default()
    });
    // The task ends on entering the goal disc, so the reference ends at its rim.
    Some((smoother.prune(&costs, &raw).length_m() - robot.goal_radius_m).max(0.0))
}
