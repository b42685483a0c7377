//! A* on the 8-connected cost grid, with the safety cost in the step cost.
//!
//! Input: a [`CostGrid`], a start and a goal in world metres. Output: a [`Path`] of cell
//! centres from the start cell to the goal cell, or `None` when the goal cannot be reached.
//!
//! Binary-SegNet Section 4.4 (Figure 13) and IRDC-Net Section 4.3 plan with "traditional
//! A* path planning with safety cost": here a step of length `l` into a cell of cost `c`
//! costs `l * (1 + safety_weight * c / 252)` ([`safety_cost_per_m`]), so the planner trades
//! length against distance from obstacles. `f = g + h` with the octile distance as `h`: it
//! never overestimates because every step costs at least its length (admissible and
//! consistent, so a closed cell is final).
//!
//! Not here: jump point search (Binary-SegNet cites it with its reference 13). JPS prunes symmetric
//! paths, which is only valid when every free cell costs the same; on the safety-cost grid
//! it would return sub-optimal paths, so this planner expands cells one by one.
//!
//! Determinism: the open list is a `BinaryHeap` ordered by `(f, g, index)` (smallest `f`,
//! then largest `g`, then smallest index), neighbours are visited in a fixed order and all
//! bookkeeping lives in `Vec`s indexed by cell: no hash map iteration order anywhere.
//!
//! Why `AStarPlanner::plan_to_region_into` plans to a goal region: a learned mask that puts
//! a wall's foot a few centimetres short lets the inflation cover a goal cell 0.28 m from
//! the wall, and A* to that cell alone finds no path (in `mr_scenario2` seed 35, with an
//! earlier floor model, 462 of 577 plans failed). Ending in the traversable cell nearest
//! the goal within the goal radius less DWA's `goal_reached_m`, as ROS `navfn`'s
//! `default_tolerance` does, keeps a robot that stops within `goal_reached_m` of the path's
//! end inside the goal region (docs/logs/2026-12-navigation-tuning.md).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::grid::{Cell, CostGrid, safety_cost_per_m};

/// A planned route: world xy points in metres, in travel order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Points `[x, y]`, metres, world frame.
    pub points_m: Vec<[f64; 2]>,
}

impl Path {
    /// The cost of the path's remainder on `grid`, from the point of the path nearest
    /// `point_m` to its end (each segment as [`CostGrid::segment_cost`] integrates it);
    /// `None` for fewer than two points or when the remainder touches a cell the robot's
    /// centre must not enter.
    pub fn remaining_cost(
        &self,
        grid: &CostGrid,
        point_m: [f64; 2],
        safety_weight: f64,
    ) -> Option<f64> {
        let p = &self.points_m;
        if p.len() < 2 {
            return None;
        }
        let (_, k, t) = crate::dwa::project(p, point_m, (0, p.len() - 1));
        let (a, b) = (p[k], p[k + 1]);
        let q = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        let mut total = grid.segment_cost(q, p[k + 1], safety_weight)?;
        for w in p[k + 1..].windows(2) {
            total += grid.segment_cost(w[0], w[1], safety_weight)?;
        }
        Some(total)
    }

    /// Sum of segment lengths, metres.
    pub fn length_m(&self) -> f64 {
        self.points_m
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum()
    }

    /// Largest absolute change of heading between consecutive segments, radians (0 for
    /// fewer than three points). Zero-length segments are skipped.
    pub fn max_heading_change_rad(&self) -> f64 {
        let mut last: Option<f64> = None;
        let mut max = 0.0_f64;
        for w in self.points_m.windows(2) {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            if dx.hypot(dy) < 1e-12 {
                continue;
            }
            let heading = dy.atan2(dx);
            if let Some(prev) = last {
                max = max.max(crate::messages::wrap_angle(heading - prev).abs());
            }
            last = Some(heading);
        }
        max
    }
}

/// Tuning of [`AStarPlanner`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AStarParams {
    /// Weight of the safety cost, dimensionless (default 2.0: a metre through the highest
    /// safety cost counts as three metres of free floor; 0 gives the shortest path).
    pub safety_weight: f64,
}

impl Default for AStarParams {
    fn default() -> Self {
        Self { safety_weight: 2.0 }
    }
}

/// An open-list entry. Ordered so that `BinaryHeap` (a max-heap) pops the smallest `f`,
/// then the largest `g` (closest to the goal), then the smallest index.
#[derive(Clone, Copy, Debug)]
struct Open {
    f: f64,
    g: f64,
    index: u32,
}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then(self.g.total_cmp(&other.g))
            .then(other.index.cmp(&self.index))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Open {}

/// Neighbour offsets in visiting order: the four edges, then the four diagonals.
const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (0, 1),
    (-1, 0),
    (0, -1),
    (1, 1),
    (-1, 1),
    (-1, -1),
    (1, -1),
];

/// No predecessor.
const NONE: u32 = u32::MAX;

/// A* planner with reusable scratch buffers: after the first plan on a grid size, a replan
/// allocates only the returned [`Path`] ([`Self::plan_into`] reuses the caller's, so it
/// allocates nothing once the open list has grown). Per-cell arrays are invalidated by bumping a
/// generation stamp rather than cleared.
#[derive(Clone, Debug, Default)]
pub struct AStarPlanner {
    /// Tuning.
    pub params: AStarParams,
    generation: u32,
    seen: Vec<u32>,
    closed: Vec<u32>,
    g: Vec<f64>,
    came_from: Vec<u32>,
    open: BinaryHeap<Open>,
    cells: Vec<u32>,
    expanded: usize,
}

impl AStarPlanner {
    /// A planner with the given tuning and empty buffers.
    pub fn new(params: AStarParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// Cells expanded (closed) by the last call to [`Self::plan`].
    pub fn expanded(&self) -> usize {
        self.expanded
    }

    /// Resizes the per-cell arrays for `n` cells and starts a new generation.
    fn prepare(&mut self, n: usize) {
        if self.seen.len() != n || self.generation == u32::MAX {
            self.seen.clear();
            self.seen.resize(n, 0);
            self.closed.clear();
            self.closed.resize(n, 0);
            self.g.resize(n, 0.0);
            self.came_from.resize(n, NONE);
            self.generation = 0;
        }
        self.generation += 1;
        self.open.clear();
        self.expanded = 0;
    }

    /// The cheapest path from the cell containing `start_m` to the cell containing
    /// `goal_m`. `None` when either lies outside the grid, the goal cell is not traversable
    /// (cost at least [`crate::grid::INSCRIBED_COST`]) or no traversable route joins them. The start
    /// cell itself may be inscribed (the robot may be pressed against a wall), but the path
    /// leaves it only through traversable cells. Diagonal steps need both side cells
    /// traversable, so the path never cuts an obstacle corner.
    pub fn plan(&mut self, grid: &CostGrid, start_m: [f64; 2], goal_m: [f64; 2]) -> Option<Path> {
        let mut path = Path::default();
        self.plan_into(grid, start_m, goal_m, &mut path)
            .then_some(path)
    }

    /// [`Self::plan`] into `out`, reusing its buffer; false (and `out` untouched) when
    /// there is no path.
    pub fn plan_into(
        &mut self,
        grid: &CostGrid,
        start_m: [f64; 2],
        goal_m: [f64; 2],
        out: &mut Path,
    ) -> bool {
        self.plan_to_region_into(grid, start_m, goal_m, 0.0, out)
    }

    /// [`Self::plan_into`] towards a goal region, the disc of `tolerance_m` around
    /// `goal_m`: the path ends in the goal's own cell when that is traversable, otherwise
    /// in the traversable cell whose centre lies nearest `goal_m` and within `tolerance_m`
    /// of it (ties: the smallest index). So a goal that an obstacle's inflation has
    /// covered (a wall close behind it, or a mask error next to it) still gets a path to
    /// the reachable part of its region, as `navfn`'s `default_tolerance` does in ROS.
    /// A tolerance of 0 (or below, or NaN) accepts the goal's cell only.
    pub fn plan_to_region_into(
        &mut self,
        grid: &CostGrid,
        start_m: [f64; 2],
        goal_m: [f64; 2],
        tolerance_m: f64,
        out: &mut Path,
    ) -> bool {
        let geo = *grid.geometry();
        let (Some(start), Some(goal)) = (geo.world_to_cell(start_m), geo.world_to_cell(goal_m))
        else {
            return false;
        };
        let Some(goal) = nearest_traversable(grid, goal, goal_m, tolerance_m) else {
            return false;
        };
        self.prepare(geo.len());
        let weight = if self.params.safety_weight.is_finite() {
            self.params.safety_weight.max(0.0)
        } else {
            0.0
        };
        let res = geo.resolution_m;
        let heuristic = |c: Cell| {
            let (dx, dy) = (c.ix.abs_diff(goal.ix) as f64, c.iy.abs_diff(goal.iy) as f64);
            res * (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy))
        };
        let stamp = self.generation;
        let start_index = geo.index(start);
        self.seen[start_index] = stamp;
        self.g[start_index] = 0.0;
        self.came_from[start_index] = NONE;
        self.open.push(Open {
            f: heuristic(start),
            g: 0.0,
            index: start_index as u32,
        });
        let goal_index = geo.index(goal);
        while let Some(node) = self.open.pop() {
            let index = node.index as usize;
            if self.closed[index] == stamp {
                continue;
            }
            self.closed[index] = stamp;
            self.expanded += 1;
            if index == goal_index {
                self.reconstruct(grid, goal_index, out);
                return true;
            }
            let cell = geo.cell(index);
            for (dx, dy) in NEIGHBOURS {
                let Some(next) = offset(cell, dx, dy) else {
                    continue;
                };
                if !geo.contains(next) || !grid.is_traversable(next) {
                    continue;
                }
                let diagonal = dx != 0 && dy != 0;
                if diagonal {
                    let side_x = offset(cell, dx, 0);
                    let side_y = offset(cell, 0, dy);
                    let clear = |c: Option<Cell>| c.is_some_and(|c| grid.is_traversable(c));
                    if !(clear(side_x) && clear(side_y)) {
                        continue;
                    }
                }
                let next_index = geo.index(next);
                if self.closed[next_index] == stamp {
                    continue;
                }
                let step_m = if diagonal {
                    res * std::f64::consts::SQRT_2
                } else {
                    res
                };
                let g = node.g + step_m * safety_cost_per_m(grid.cost(next), weight);
                if self.seen[next_index] != stamp || g < self.g[next_index] {
                    self.seen[next_index] = stamp;
                    self.g[next_index] = g;
                    self.came_from[next_index] = node.index;
                    self.open.push(Open {
                        f: g + heuristic(next),
                        g,
                        index: next_index as u32,
                    });
                }
            }
        }
        false
    }

    /// Walks `came_from` back from the goal and writes the cell centres in travel order.
    fn reconstruct(&mut self, grid: &CostGrid, goal_index: usize, out: &mut Path) {
        self.cells.clear();
        let mut at = goal_index as u32;
        while at != NONE {
            self.cells.push(at);
            at = self.came_from[at as usize];
        }
        let geo = grid.geometry();
        out.points_m.clear();
        out.points_m.extend(
            self.cells
                .iter()
                .rev()
                .map(|&i| geo.cell_to_world(geo.cell(i as usize))),
        );
    }
}

/// `goal` itself when traversable, else the traversable cell nearest `goal_m` whose centre
/// lies within `tolerance_m` of it (ties: the smallest index), or `None`.
fn nearest_traversable(
    grid: &CostGrid,
    goal: Cell,
    goal_m: [f64; 2],
    tolerance_m: f64,
) -> Option<Cell> {
    if grid.is_traversable(goal) {
        return Some(goal);
    }
    // NaN counts as no tolerance.
    if tolerance_m.is_nan() || tolerance_m <= 0.0 {
        return None;
    }
    let geo = grid.geometry();
    let reach = (tolerance_m / geo.resolution_m)
        .ceil()
        .min(geo.len() as f64) as usize
        + 1;
    let mut best: Option<(f64, Cell)> = None;
    for iy in goal.iy.saturating_sub(reach)..=(goal.iy + reach).min(geo.height - 1) {
        for ix in goal.ix.saturating_sub(reach)..=(goal.ix + reach).min(geo.width - 1) {
            let cell = Cell { ix, iy };
            let [x, y] = geo.cell_to_world(cell);
            let d2 = (x - goal_m[0]).powi(2) + (y - goal_m[1]).powi(2);
            // Rows, then columns, ascend: a strict `<` keeps the smallest index on ties.
            if d2 <= tolerance_m * tolerance_m
                && best.is_none_or(|(b, _)| d2 < b)
                && grid.is_traversable(cell)
            {
                best = Some((d2, cell));
            }
        }
    }
    best.map(|(_, cell)| cell)
}

/// `cell + (dx, dy)`, or `None` below zero (the upper bound is checked by the caller).
fn offset(cell: Cell, dx: i64, dy: i64) -> Option<Cell> {
    Some(Cell {
        ix: cell.ix.checked_add_signed(dx as isize)?,
        iy: cell.iy.checked_add_signed(dy as isize)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GridMap, InflationParams};

    fn empty(n: usize) -> GridMap {
        GridMap::new([0.0, 0.0], 0.1, n, n).expect("valid grid")
    }

    #[test]
    fn heap_pops_smallest_f_then_largest_g_then_smallest_index() {
        let mut heap = BinaryHeap::new();
        for (f, g, index) in [(2.0, 0.0, 1), (1.0, 0.5, 7), (1.0, 0.9, 9), (1.0, 0.9, 3)] {
            heap.push(Open { f, g, index });
        }
        let order: Vec<u32> = std::iter::from_fn(|| heap.pop().map(|o| o.index)).collect();
        assert_eq!(order, vec![3, 9, 7, 1]);
    }

    #[test]
    fn remaining_cost_runs_from_the_nearest_point_to_the_end() {
        let costs = empty(40).inflate(&InflationParams::default());
        let path = Path {
            points_m: vec![[0.5, 0.5], [2.5, 0.5], [2.5, 3.5]],
        };
        // Free floor costs its length: from the foot of (1.0, 0.9) on the first segment,
        // 1.5 m to the corner and 3 m up.
        let c = path.remaining_cost(&costs, [1.0, 0.9], 0.0).expect("free");
        assert!((c - 4.5).abs() < 1e-9, "{c}");
        // Nearest the second segment: only its part above the foot counts.
        let c = path.remaining_cost(&costs, [2.9, 3.0], 0.0).expect("free");
        assert!((c - 0.5).abs() < 1e-9, "{c}");
        // An obstacle on the remainder makes it impassable; one behind the robot does not.
        let mut map = empty(40);
        map.set_obstacle(Cell { ix: 25, iy: 30 });
        let costs = map.inflate(&InflationParams::default());
        assert_eq!(path.remaining_cost(&costs, [1.0, 0.5], 0.0), None);
        let mut map = empty(40);
        map.set_obstacle(Cell { ix: 8, iy: 5 });
        let costs = map.inflate(&InflationParams::default());
        assert!(path.remaining_cost(&costs, [2.5, 2.0], 0.0).is_some());
        assert_eq!(
            Path::default().remaining_cost(&costs, [0.0, 0.0], 0.0),
            None
        );
    }

    #[test]
    fn start_equal_to_goal_is_a_single_point() {
        let costs = empty(10).inflate(&InflationParams::default());
        let path = AStarPlanner::default()
            .plan(&costs, [0.55, 0.55], [0.52, 0.58])
            .expect("reachable");
        assert_eq!(path.points_m, vec![[0.55, 0.55]]);
    }

    #[test]
    fn no_corner_cutting_between_diagonal_obstacles() {
        let mut map = GridMap::new([0.0, 0.0], 1.0, 3, 3).expect("valid grid");
        map.set_obstacle(Cell { ix: 1, iy: 0 });
        map.set_obstacle(Cell { ix: 0, iy: 1 });
        let params = InflationParams {
            robot_radius_m: 0.1,
            inflation_radius_m: 0.1,
            cost_scaling_per_m: 1.0,
        };
        let costs = map.inflate(&params);
        assert!(
            AStarPlanner::default()
                .plan(&costs, [0.5, 0.5], [2.5, 2.5])
                .is_none()
        );
    }

    #[test]
    fn outside_or_lethal_goal_is_none() {
        let mut map = empty(10);
        map.set_obstacle(Cell { ix: 8, iy: 8 });
        let costs = map.inflate(&InflationParams::default());
        let mut planner = AStarPlanner::default();
        assert!(planner.plan(&costs, [0.15, 0.15], [5.0, 0.5]).is_none());
        assert!(planner.plan(&costs, [0.15, 0.15], [0.85, 0.85]).is_none());
    }

    /// A 2 cm grid with a wall along x = 1.0 m: inscribed out to 0.8 m (robot radius
    /// 0.2 m), and a goal at x = 0.85 m inside that band.
    fn wall_and_goal() -> (CostGrid, [f64; 2]) {
        let mut map = GridMap::new([0.0, 0.0], 0.02, 60, 40).expect("valid grid");
        for iy in 0..40 {
            map.set_obstacle(Cell { ix: 50, iy });
        }
        let params = InflationParams {
            robot_radius_m: 0.2,
            inflation_radius_m: 0.4,
            cost_scaling_per_m: 10.0,
        };
        (map.inflate(&params), [0.85, 0.41])
    }

    #[test]
    fn a_covered_goal_needs_a_tolerance() {
        let (costs, goal) = wall_and_goal();
        let goal_cell = costs.geometry().world_to_cell(goal).expect("inside");
        assert!(!costs.is_traversable(goal_cell), "the goal is inscribed");
        let mut planner = AStarPlanner::default();
        let mut path = Path::default();
        for tolerance in [0.0, -1.0, f64::NAN, 0.04] {
            assert!(
                !planner.plan_to_region_into(&costs, [0.21, 0.41], goal, tolerance, &mut path),
                "tolerance {tolerance}: no traversable cell within it"
            );
        }
        assert!(
            path.points_m.is_empty(),
            "a failed plan leaves the path alone"
        );
    }

    #[test]
    fn a_covered_goal_is_reached_at_the_nearest_traversable_cell_of_its_region() {
        let (costs, goal) = wall_and_goal();
        let mut planner = AStarPlanner::default();
        let mut path = Path::default();
        assert!(planner.plan_to_region_into(&costs, [0.21, 0.41], goal, 0.07, &mut path));
        let end = *path.points_m.last().expect("a path");
        let end_cell = costs.geometry().world_to_cell(end).expect("inside");
        assert!(costs.is_traversable(end_cell));
        let d = (end[0] - goal[0]).hypot(end[1] - goal[1]);
        assert!(d <= 0.07, "the end lies in the region: {d}");
        // No traversable cell of the region lies nearer the goal than the end does.
        let geo = costs.geometry();
        for index in 0..geo.len() {
            let cell = geo.cell(index);
            let [x, y] = geo.cell_to_world(cell);
            let dc = (x - goal[0]).hypot(y - goal[1]);
            if costs.is_traversable(cell) && dc <= 0.07 {
                assert!(
                    dc >= d - 1e-12,
                    "{cell:?} at {dc} is nearer than the end at {d}"
                );
            }
        }
        // The goal's own cell when it is traversable, whatever the tolerance.
        let free_goal = [0.5, 0.41];
        assert!(planner.plan_to_region_into(&costs, [0.21, 0.41], free_goal, 0.07, &mut path));
        let mut exact = Path::default();
        assert!(planner.plan_into(&costs, [0.21, 0.41], free_goal, &mut exact));
        assert_eq!(path, exact);
    }
}
