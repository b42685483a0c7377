//! Path tracking, the adaptive weights, and the objective of a rollout.

use crate::grid::{Cell, CostGrid, LETHAL_COST};
use crate::messages::{Pose2, VelocityCommand, wrap_angle};

use super::*;

/// Distance from `q` to segment `a b` and the parameter of the closest point.
pub(crate) fn segment_distance(q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((a[0] + t * dx - q[0]).hypot(a[1] + t * dy - q[1]), t)
}

pub(super) fn seg_len(points: &[[f64; 2]], i: usize) -> f64 {
    (points[i + 1][0] - points[i][0]).hypot(points[i + 1][1] - points[i][1])
}

/// Closest point of segments `[first, last)` to `q`: `(distance, segment, parameter)`.
pub(crate) fn project(
    points: &[[f64; 2]],
    q: [f64; 2],
    (first, last): (usize, usize),
) -> (f64, usize, f64) {
    let mut best = ((points[0][0] - q[0]).hypot(points[0][1] - q[1]), 0, 0.0);
    if points.len() > 1 {
        best.0 = f64::INFINITY;
    }
    for i in first..last.min(points.len().saturating_sub(1)) {
        let (d, t) = segment_distance(q, points[i], points[i + 1]);
        if d < best.0 {
            best = (d, i, t);
        }
    }
    best
}

/// The point `distance_m` along the path past parameter `t` of segment `seg`, moved on to
/// later vertices while it lies in an inscribed cell (the goal at worst).
pub(super) fn point_ahead(
    costs: &CostGrid,
    points: &[[f64; 2]],
    seg: usize,
    t: f64,
    distance_m: f64,
) -> [f64; 2] {
    let n_seg = points.len().saturating_sub(1);
    let mut remaining = distance_m.max(0.0);
    let mut i = seg;
    let mut t = t;
    let mut target = points[points.len() - 1];
    while i < n_seg {
        let len = seg_len(points, i);
        let left = (1.0 - t) * len;
        if remaining <= left && len > 0.0 {
            let u = t + remaining / len;
            let (a, b) = (points[i], points[i + 1]);
            target = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
            break;
        }
        remaining -= left;
        (i, t) = (i + 1, 0.0);
    }
    let traversable = |q: [f64; 2]| {
        costs
            .geometry()
            .world_to_cell(q)
            .is_some_and(|c| costs.is_traversable(c))
    };
    while !traversable(target) && i < n_seg {
        i += 1;
        target = points[i];
    }
    target
}

/// Updates the closest segment and finds the scoring window.
pub(super) fn track(
    p: &DwaParams,
    costs: &CostGrid,
    state: &mut DwaState,
    pose: Pose2,
    points: &[[f64; 2]],
) -> Tracking {
    let q = [pose.x, pose.y];
    let goal = points[points.len() - 1];
    let goal_distance_m = (goal[0] - q[0]).hypot(goal[1] - q[1]);
    let n_seg = points.len() - 1;
    // Closest segment at or after the last one (ties: the earliest), so progress along a
    // path that passes near itself does not jump back.
    let first = state.segment.min(n_seg.saturating_sub(1));
    let (deviation_m, best, _) = project(points, q, (first, n_seg));
    state.segment = best;
    // Trajectory ends are scored against the path up to `reach` past the closest point.
    let reach = p.lookahead_m.max(0.0) + p.max_speed_mps.max(0.0) * p.horizon_secs.max(0.0);
    let (mut last, mut arc) = (best, 0.0);
    while last < n_seg && arc <= reach {
        arc += seg_len(points, last);
        last += 1;
    }
    let obstructed =
        (best..last).any(|i| costs.segment_cost(points[i], points[i + 1], 0.0).is_none());
    let lookahead_m = line_of_sight_lookahead(p, costs, q, points, (best, last));
    Tracking {
        deviation_m,
        obstructed,
        goal_distance_m,
        segments: (best, last),
        lookahead_m,
    }
}

/// The step's lookahead (see [`DwaParams::min_lookahead_m`]): `lookahead_m`, shortened in
/// quarter steps towards `min_lookahead_m` while the line from `q` to the point that far
/// past `q`'s projection on the path is not clear.
fn line_of_sight_lookahead(
    p: &DwaParams,
    costs: &CostGrid,
    q: [f64; 2],
    points: &[[f64; 2]],
    segments: (usize, usize),
) -> f64 {
    let (far, near) = (p.lookahead_m.max(0.0), p.min_lookahead_m.max(0.0));
    if near >= far {
        return far;
    }
    let (_, seg, t) = project(points, q, segments);
    let step = 0.25 * (far - near);
    let mut d = far;
    while d > near + 1e-9 {
        let target = point_ahead(costs, points, seg, t, d);
        if line_is_clear(costs, q, target) {
            return d;
        }
        d -= step;
    }
    near
}

/// Whether the straight line `a -> b`, sampled every half cell, meets no cell the robot's
/// centre cannot enter once it has left the cells it starts in (the robot may start in
/// an inscribed cell, pressed against an obstacle, and leave it).
fn line_is_clear(costs: &CostGrid, a: [f64; 2], b: [f64; 2]) -> bool {
    let g = costs.geometry();
    let length = (b[0] - a[0]).hypot(b[1] - a[1]);
    let n = (2.0 * length / g.resolution_m).ceil().max(1.0) as usize;
    let mut left_start = false;
    for i in 0..=n {
        let u = i as f64 / n as f64;
        let point = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
        let free = g
            .world_to_cell(point)
            .is_some_and(|c| costs.is_traversable(c));
        if free {
            left_start = true;
        } else if left_start {
            return false;
        }
    }
    true
}

/// Fraction of in-grid cells within `radius_m` of `q` that hold an obstacle.
pub(super) fn obstacle_density(costs: &CostGrid, q: [f64; 2], radius_m: f64) -> f64 {
    let g = costs.geometry();
    let Some(centre) = g.world_to_cell(q) else {
        return 1.0;
    };
    let r = (radius_m.max(0.0) / g.resolution_m).ceil() as usize;
    let (mut hits, mut total) = (0usize, 0usize);
    for iy in centre.iy.saturating_sub(r)..=(centre.iy + r).min(g.height - 1) {
        for ix in centre.ix.saturating_sub(r)..=(centre.ix + r).min(g.width - 1) {
            let (dx, dy) = (ix.abs_diff(centre.ix), iy.abs_diff(centre.iy));
            if dx * dx + dy * dy <= r * r {
                total += 1;
                hits += usize::from(costs.cost(Cell { ix, iy }) == LETHAL_COST);
            }
        }
    }
    hits as f64 / total.max(1) as f64
}

/// Adapted weights and speed limit for this step, written into `out`.
pub(super) fn adapt(
    p: &DwaParams,
    costs: &CostGrid,
    pose: Pose2,
    velocity: VelocityCommand,
    tracking: &Tracking,
    out: &mut DwaOutput,
) {
    let a = &p.adaptive;
    let (mut crowding, mut far) = (0.0, 0.0);
    if a.enabled {
        let q = [pose.x, pose.y];
        let near_m = costs.clearance_m(q) - p.robot_radius_m;
        let nearness = 1.0 - near_m / a.near_distance_m.max(1e-6);
        let density =
            obstacle_density(costs, q, a.density_radius_m) / a.density_saturation.max(1e-6);
        let cap = p.obstacle_distance_cap_m.max(1e-6);
        // An obstacle beyond the goal (often the wall behind it) obstructs nothing.
        let ahead_cap = cap.min(tracking.goal_distance_m.max(1e-6));
        let ahead = 1.0 - free_travel(p, costs, pose, velocity, 0.0).min(ahead_cap) / ahead_cap;
        crowding = nearness.max(density).max(ahead).clamp(0.0, 1.0);
        far = (tracking.deviation_m / a.path_deviation_saturation_m.max(1e-6)).clamp(0.0, 1.0);
    }
    let w = p.weights;
    out.weights = DwaWeights {
        heading: w.heading * (1.0 + a.path_gain * far),
        clearance: w.clearance * (1.0 + a.clearance_gain * crowding),
        velocity: w.velocity,
        path: if tracking.obstructed {
            0.0
        } else {
            w.path * (1.0 + a.path_gain * far)
        },
    };
    out.max_speed_mps = p.max_speed_mps * (1.0 - (1.0 - a.min_speed_ratio) * crowding);
    if p.goal_slowdown_m > 0.0 {
        let ramp = (tracking.goal_distance_m / p.goal_slowdown_m).clamp(0.1, 1.0);
        out.max_speed_mps = out.max_speed_mps.min(p.max_speed_mps * ramp);
    }
    out.lookahead_m = tracking.lookahead_m;
    out.crowding = crowding;
    out.path_deviation_m = tracking.deviation_m;
}

impl Scoring<'_> {
    /// The objective for one admissible trajectory, and its heading target.
    pub(super) fn score(&self, trajectory: &[Pose2], v: f64, free_m: f64) -> (f64, [f64; 2]) {
        let p = self.params;
        let end = trajectory[trajectory.len() - 1];
        let (d, seg, t) = project(self.points, [end.x, end.y], self.tracking.segments);
        let target = point_ahead(self.costs, self.points, seg, t, self.tracking.lookahead_m);
        let (tx, ty) = (target[0] - end.x, target[1] - end.y);
        let heading = if tx.hypot(ty) < 1e-6 {
            1.0
        } else {
            1.0 - wrap_angle(ty.atan2(tx) - end.yaw).abs() / std::f64::consts::PI
        };
        let unit = |x: f64, cap: f64| {
            if cap > 0.0 {
                (x / cap).clamp(0.0, 1.0)
            } else {
                1.0
            }
        };
        // Free travel as far as the goal is as good as any: the robot stops there, so what
        // lies beyond (often a wall) must not make a circle beat the way in.
        let dist_cap = p
            .obstacle_distance_cap_m
            .min(self.tracking.goal_distance_m.max(p.goal_reached_m));
        let dist = unit(free_m, dist_cap);
        let velocity = if p.max_speed_mps > 0.0 {
            v / p.max_speed_mps
        } else {
            0.0
        };
        let path = 1.0 - unit(d, p.path_distance_cap_m);
        let w = &self.weights;
        let score =
            w.heading * heading + w.clearance * dist + w.velocity * velocity + w.path * path;
        (score, target)
    }
}
