//! The dynamic window approach (Fox, Burgard and Thrun 1997), adaptive, following a path.
//!
//! Inputs ([`DwaInput`]): the robot's [`Pose2`], its current body velocity, the global
//! [`Path`] and the [`CostGrid`] (its distance transform gives clearance).
//! Outputs ([`DwaOutput`]): a [`VelocityCommand`], whether the robot is blocked, and the
//! chosen trajectory ([`DwaPlanner::trajectory`]) for recording.
//!
//! Each step searches the *dynamic window* `[v - a dt, v + a dt] x [w - aw dt, w + aw dt]`
//! (one `control_period_secs`, clipped to the speed limits), forward simulates every sample
//! with the unicycle model for `horizon_secs` and keeps the admissible one with the highest
//! `G = alpha heading + beta dist + gamma velocity + delta path` (Fox et al. Eq. 8 plus a
//! path-distance term, as ROS `dwa_local_planner`). Terms, each in [0, 1]:
//! - heading: `1 - |angle from the trajectory's end heading to its target| / pi`; the target
//!   lies `lookahead_m` along the path past the end point's projection on the path, moved
//!   further on while it falls in an inscribed cell (a path through a new obstacle aims the
//!   robot past it);
//! - dist (Fox's clearance term): free travel along the sample's curvature before the disc
//!   would touch an obstacle, from the distance transform, saturating at
//!   `obstacle_distance_cap_m`, or at the distance to the goal when that is shorter (the
//!   straight ray from the end pose for a rotation in place); a turn that closes its circle
//!   without touching counts as its length, not the cap, since it goes nowhere;
//! - velocity: `v / max_speed_mps`;
//! - path: `1 - d / path_distance_cap_m` for the end point's distance `d` to the path.
//!
//! A sample is *admissible* when no pose of its trajectory comes closer to an obstacle than
//! `robot_radius_m + safety_margin_m` and, if it moves, its curvature stays free for at least
//! `min_check_distance_m` (so a slow sample cannot look safe only because it goes nowhere
//! within the horizon). This is stricter than Fox's braking-distance rule: touching
//! trajectories are rejected outright. A robot already inside the margin may take
//! trajectories that never get closer than it already is less half the margin (and never
//! closer than its radius), so it can leave or graze on past the obstacle.
//!
//! *Adaptive DWA* (Binary-SegNet Section 4.4 cites it as its reference 13; the rule is ours):
//! `crowding` in [0, 1] is the largest of the obstacle-cell fraction within
//! `density_radius_m` (over `density_saturation`), the nearness
//! `1 - (clearance - radius) / near_distance_m`, and the obstruction ahead
//! `1 - dist(current v, w) / obstacle_distance_cap_m` (an obstacle on the current course
//! counts before it is near); `far` in [0, 1] is the distance to the path over
//! `path_deviation_saturation_m`. Then `beta *= 1 + clearance_gain * crowding`, the
//! speed limit scales by `1 - (1 - min_speed_ratio) * crowding`, and `alpha`, `delta *= 1 +
//! path_gain * far`. Within `goal_slowdown_m` of the goal the speed limit is also capped by
//! a ramp of `max_speed_mps` down to the goal (the smaller of the two limits, not their
//! product). The obstruction ahead only counts up to the goal distance.
//! While the path within reach runs through a cell the robot cannot enter (an obstacle the
//! global plan did not know), `delta` is 0: the robot leaves the path and, aiming past the
//! obstruction with the heading term, behaves as Fox's goal-directed DWA until it is back.
//!
//! `blocked` is set when no admissible sample moves at least `min_progress_speed_mps` (or
//! the window's top speed, when that is lower): the caller should replan or rotate in place.
//! Allocation-free after the first step: samples are enumerated, trajectories swap between
//! two preallocated buffers.

use serde::{Deserialize, Serialize};

use crate::astar::Path;
use crate::grid::{Cell, CostGrid, LETHAL_COST};
use crate::messages::{Pose2, VelocityCommand, wrap_angle};

/// The objective's weights (as given, or as adapted for one step). The defaults were
/// chosen on `tests/planners.rs`' scenes: with `heading` at 1.0 the robot turns back
/// towards the path too early and boxes itself in beside an obstacle on the path.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DwaWeights {
    /// Alpha: heading towards the lookahead point (default 0.5).
    pub heading: f64,
    /// Beta: free travel before an obstacle, Fox's "dist" (default 1.2).
    pub clearance: f64,
    /// Gamma: forward speed (default 0.8).
    pub velocity: f64,
    /// Delta: closeness of the trajectory end to the path (default 0.6).
    pub path: f64,
}

impl Default for DwaWeights {
    fn default() -> Self {
        Self {
            heading: 0.5,
            clearance: 1.2,
            velocity: 0.8,
            path: 0.6,
        }
    }
}

/// How the weights and the speed limit adapt (see the module docs for the rule).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveParams {
    /// Off: the weights and speed limit are used as given (default true).
    pub enabled: bool,
    /// Radius of the disc in which obstacle cells are counted, metres (default 0.8).
    pub density_radius_m: f64,
    /// Obstacle-cell fraction that counts as fully crowded (default 0.15).
    pub density_saturation: f64,
    /// Clearance beyond the robot radius under which nearness starts, metres (default 0.4).
    pub near_distance_m: f64,
    /// Clearance weight gain at full crowding (default 2.0: beta triples).
    pub clearance_gain: f64,
    /// Speed limit fraction at full crowding (default 0.4).
    pub min_speed_ratio: f64,
    /// Path distance at which `far` saturates, metres (default 0.5).
    pub path_deviation_saturation_m: f64,
    /// Heading and path weight gain when far from the path (default 1.0: they double).
    pub path_gain: f64,
}

impl Default for AdaptiveParams {
    fn default() -> Self {
        Self {
            enabled: true,
            density_radius_m: 0.8,
            density_saturation: 0.15,
            near_distance_m: 0.4,
            clearance_gain: 2.0,
            min_speed_ratio: 0.4,
            path_deviation_saturation_m: 0.5,
            path_gain: 1.0,
        }
    }
}

/// Tuning of [`DwaPlanner`]. Defaults suit a 0.2 m radius indoor robot at 0.5 m/s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DwaParams {
    /// Forward speed limit, m/s (default 0.5). The planner never reverses.
    pub max_speed_mps: f64,
    /// Turn rate limit, rad/s (default 1.5).
    pub max_turn_rate_radps: f64,
    /// Linear acceleration limit, m/s^2 (default 0.5).
    pub max_accel_mps2: f64,
    /// Angular acceleration limit, rad/s^2 (default 3.0).
    pub max_angular_accel_radps2: f64,
    /// Time between commands, the window's width, seconds (default 0.1).
    pub control_period_secs: f64,
    /// Forward simulation horizon, seconds (default 2.0).
    pub horizon_secs: f64,
    /// Integration step of the forward simulation, seconds (default 0.1).
    pub sim_step_secs: f64,
    /// Linear speed samples across the window (default 11).
    pub linear_samples: usize,
    /// Turn rate samples across the window (default 21).
    pub angular_samples: usize,
    /// Robot disc radius, metres (default 0.2).
    pub robot_radius_m: f64,
    /// Extra clearance a trajectory must keep, metres (default 0.05: covers the
    /// clearance interpolation error, about 0.2 cell at a corner, with room to spare).
    pub safety_margin_m: f64,
    /// Least free travel along its curvature a moving sample needs, metres (default 0.3).
    pub min_check_distance_m: f64,
    /// Least speed that counts as progress for `blocked`, m/s (default 0.05).
    pub min_progress_speed_mps: f64,
    /// Distance along the path from a trajectory end's projection to its heading target,
    /// metres (default 0.6).
    pub lookahead_m: f64,
    /// Free travel at which the dist term saturates, metres (default 1.5).
    pub obstacle_distance_cap_m: f64,
    /// Path distance at which the path term reaches 0, metres (default 0.5).
    pub path_distance_cap_m: f64,
    /// Distance from the goal within which the speed limit ramps down, metres (0.5).
    pub goal_slowdown_m: f64,
    /// A rollout that comes this close to the path's end stops there and needs no free
    /// travel beyond it, metres (default 0.05).
    pub goal_reached_m: f64,
    /// The objective's weights before adaptation.
    pub weights: DwaWeights,
    /// The adaptation rule.
    pub adaptive: AdaptiveParams,
}

impl Default for DwaParams {
    fn default() -> Self {
        Self {
            max_speed_mps: 0.5,
            max_turn_rate_radps: 1.5,
            max_accel_mps2: 0.5,
            max_angular_accel_radps2: 3.0,
            control_period_secs: 0.1,
            horizon_secs: 2.0,
            sim_step_secs: 0.1,
            linear_samples: 11,
            angular_samples: 21,
            robot_radius_m: 0.2,
            safety_margin_m: 0.05,
            min_check_distance_m: 0.3,
            min_progress_speed_mps: 0.05,
            lookahead_m: 0.6,
            obstacle_distance_cap_m: 1.5,
            path_distance_cap_m: 0.5,
            goal_slowdown_m: 0.5,
            goal_reached_m: 0.05,
            weights: DwaWeights::default(),
            adaptive: AdaptiveParams::default(),
        }
    }
}

/// What the planner remembers between steps: progress along the path. Reset it (to
/// `default()`) when the path is replaced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DwaState {
    /// Index of the path segment closest to the robot at the last step; the next step
    /// searches from here to the path's end, so it never decreases.
    pub segment: usize,
}

/// One step's inputs.
#[derive(Clone, Copy, Debug)]
pub struct DwaInput<'a> {
    /// Robot pose, world frame.
    pub pose: Pose2,
    /// Current body velocity (measured, or the last command).
    pub velocity: VelocityCommand,
    /// The global path to follow.
    pub path: &'a Path,
    /// The cost grid and its clearance.
    pub costs: &'a CostGrid,
}

/// One step's result.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DwaOutput {
    /// The command: the best admissible sample, or a full-rate brake when there is none.
    pub command: VelocityCommand,
    /// No admissible sample makes progress: replan or rotate in place.
    pub blocked: bool,
    /// Admissible samples in the window.
    pub admissible: usize,
    /// Objective value of the chosen sample (0 when braking).
    pub score: f64,
    /// The weights after adaptation.
    pub weights: DwaWeights,
    /// The speed limit after adaptation and goal slowdown, m/s.
    pub max_speed_mps: f64,
    /// Crowding in [0, 1] (see the module docs).
    pub crowding: f64,
    /// Distance from the robot to the path, metres.
    pub path_deviation_m: f64,
    /// The chosen trajectory's heading target on the path, world metres.
    pub target_m: [f64; 2],
}

/// Where the robot stands relative to the path.
struct Tracking {
    deviation_m: f64,
    /// The path within the scoring window crosses a cell the robot cannot enter.
    obstructed: bool,
    goal_distance_m: f64,
    /// Segments `[first, last)` against which trajectory ends are scored.
    segments: (usize, usize),
}

/// What scoring a trajectory needs besides the trajectory.
struct Scoring<'a> {
    params: &'a DwaParams,
    weights: DwaWeights,
    tracking: Tracking,
    points: &'a [[f64; 2]],
    costs: &'a CostGrid,
}

/// The planner: tuning plus two trajectory buffers.
#[derive(Clone, Debug)]
pub struct DwaPlanner {
    /// Tuning.
    pub params: DwaParams,
    candidate: Vec<Pose2>,
    best: Vec<Pose2>,
}

impl DwaPlanner {
    /// A planner with buffers sized for the horizon.
    pub fn new(params: DwaParams) -> Self {
        let capacity = horizon_steps(&params) + 1;
        Self {
            params,
            candidate: Vec::with_capacity(capacity),
            best: Vec::with_capacity(capacity),
        }
    }

    /// The trajectory chosen by the last step (starting at the robot's pose), world frame.
    pub fn trajectory(&self) -> &[Pose2] {
        &self.best
    }

    /// One control step: see the module docs.
    pub fn step(&mut self, state: &mut DwaState, input: &DwaInput) -> DwaOutput {
        let p = &self.params;
        let pose = input.pose;
        self.best.clear();
        self.best.push(pose);
        let finite_pose = pose.x.is_finite() && pose.y.is_finite() && pose.yaw.is_finite();
        let v_in = input.velocity;
        let finite_velocity = v_in.linear_mps.is_finite() && v_in.angular_radps.is_finite();
        let points = &input.path.points_m[..];
        let mut out = DwaOutput {
            blocked: true,
            ..DwaOutput::default()
        };
        if !finite_velocity {
            return out;
        }
        out.command = brake_command(p, v_in);
        if !finite_pose || points.is_empty() {
            return out;
        }
        let tracking = track(p, input.costs, state, pose, points);
        adapt(p, input.costs, pose, input.velocity, &tracking, &mut out);
        let scoring = Scoring {
            params: p,
            weights: out.weights,
            tracking,
            points,
            costs: input.costs,
        };
        let dt = p.control_period_secs;
        let (v, w) = (input.velocity.linear_mps, input.velocity.angular_radps);
        let v_lo = (v - p.max_accel_mps2 * dt)
            .max(0.0)
            .min(v + p.max_accel_mps2 * dt);
        let v_hi = (v + p.max_accel_mps2 * dt).min(out.max_speed_mps).max(v_lo);
        let w_lim = p.max_turn_rate_radps;
        let w_lo = (w - p.max_angular_accel_radps2 * dt).max(-w_lim);
        let w_hi = (w + p.max_angular_accel_radps2 * dt).min(w_lim).max(w_lo);
        let progress_speed = p.min_progress_speed_mps.min(v_hi);
        let mut best_score = f64::NEG_INFINITY;
        let mut progress = false;
        for i in 0..p.linear_samples.max(1) {
            let vs = sample(v_lo, v_hi, i, p.linear_samples);
            for j in 0..p.angular_samples.max(1) {
                let ws = sample(w_lo, w_hi, j, p.angular_samples);
                let goal = points[points.len() - 1];
                let Some(free_m) =
                    simulate(p, input.costs, pose, goal, vs, ws, &mut self.candidate)
                else {
                    continue;
                };
                out.admissible += 1;
                progress |= vs > 0.0 && vs >= progress_speed;
                let (score, target_m) = scoring.score(&self.candidate, vs, free_m);
                if score > best_score {
                    best_score = score;
                    out.score = score;
                    out.target_m = target_m;
                    out.command = VelocityCommand {
                        linear_mps: vs,
                        angular_radps: ws,
                    };
                    std::mem::swap(&mut self.candidate, &mut self.best);
                }
            }
        }
        out.blocked = !progress;
        out
    }
}

/// Integration steps over the horizon.
fn horizon_steps(p: &DwaParams) -> usize {
    ((p.horizon_secs / p.sim_step_secs - 1e-9).ceil() as usize).clamp(1, 10_000)
}

/// The `i`-th of `n` evenly spread values in `[lo, hi]` (the midpoint when `n` is 1).
fn sample(lo: f64, hi: f64, i: usize, n: usize) -> f64 {
    if n <= 1 {
        0.5 * (lo + hi)
    } else {
        lo + (hi - lo) * i as f64 / (n - 1) as f64
    }
}

/// Decelerate both speeds towards zero at the acceleration limits.
fn brake_command(p: &DwaParams, current: VelocityCommand) -> VelocityCommand {
    let dt = p.control_period_secs;
    let toward_zero = |x: f64, step: f64| x - x.clamp(-step, step);
    VelocityCommand {
        linear_mps: toward_zero(current.linear_mps, p.max_accel_mps2 * dt),
        angular_radps: toward_zero(current.angular_radps, p.max_angular_accel_radps2 * dt),
    }
}

/// One unicycle step of `ds` metres at curvature `kappa` (1/m), midpoint heading.
fn arc_step(s: Pose2, kappa: f64, ds: f64) -> Pose2 {
    let mid = s.yaw + 0.5 * kappa * ds;
    Pose2::new(
        s.x + ds * mid.cos(),
        s.y + ds * mid.sin(),
        wrap_angle(s.yaw + kappa * ds),
    )
}

/// The least clearance a trajectory from a pose with `start` clearance may reach: the
/// robot radius plus margin or, inside the margin, a little less than where it stands
/// (half the margin, never below the radius), so grazing past an obstacle is allowed
/// (requiring the clearance never to drop at all left only turns in place there, and the
/// best of those could be standing still).
fn clearance_limit(p: &DwaParams, start: f64) -> f64 {
    let tolerance = 0.5 * p.safety_margin_m.max(0.0);
    let relaxed = (start - tolerance).max(p.robot_radius_m.min(start - 1e-9));
    (p.robot_radius_m + p.safety_margin_m).min(relaxed)
}

/// Forward simulates `(v, w)` into `out`; the free travel along the sample's curvature
/// (capped, and at most one full circle), or `None` when the sample is not admissible.
/// Rolls `(v, w)` out over the horizon. `None` when the disc comes closer to an obstacle
/// than its radius plus margin, or when it would end with less than `min_check_distance_m`
/// of free travel ahead (or less than its distance to the goal, when that is shorter). A
/// rollout that reaches the path's end (within
/// `goal_reached_m`) stops there and counts as fully free: the robot stops at its goal,
/// so what lies beyond (often a wall) does not matter.
fn simulate(
    p: &DwaParams,
    costs: &CostGrid,
    pose: Pose2,
    goal: [f64; 2],
    v: f64,
    w: f64,
    out: &mut Vec<Pose2>,
) -> Option<f64> {
    let limit = clearance_limit(p, costs.clearance_m([pose.x, pose.y]));
    let steps = horizon_steps(p);
    let dt = p.sim_step_secs;
    out.clear();
    out.push(pose);
    let mut s = pose;
    for _ in 0..steps {
        let mid = s.yaw + 0.5 * w * dt;
        s = Pose2::new(
            s.x + v * dt * mid.cos(),
            s.y + v * dt * mid.sin(),
            wrap_angle(s.yaw + w * dt),
        );
        if costs.clearance_m([s.x, s.y]) < limit {
            return None;
        }
        out.push(s);
        if (s.x - goal[0]).hypot(s.y - goal[1]) <= p.goal_reached_m {
            return Some(p.obstacle_distance_cap_m.max(p.min_check_distance_m));
        }
    }
    let command = VelocityCommand {
        linear_mps: v,
        angular_radps: w,
    };
    let free = free_travel(p, costs, s, command, v.max(0.0) * dt * steps as f64);
    // Near the goal the robot will stop before the required free travel runs out.
    let to_goal = (s.x - goal[0]).hypot(s.y - goal[1]) + v.max(0.0) * dt * steps as f64;
    if v > 0.0 && free < p.min_check_distance_m.min(to_goal) {
        return None;
    }
    // A turn that closes its circle without touching is safe but goes nowhere: for the
    // score it is worth its length, not the cap (else a slow, tight circle beside an
    // obstacle, where crowding triples the clearance weight, outscores every way forward).
    if v > 1e-9 && w.abs() > 1e-9 {
        let circle_m = std::f64::consts::TAU * v / w.abs();
        return Some(free.min(circle_m.max(v * dt * steps as f64)));
    }
    Some(free)
}

/// Fox's dist: from `s`, having already travelled `travelled_m` without touching, continue
/// along the curvature `w / v` (a straight ray when `v` is about 0) in cell-sized steps
/// until the disc would touch; the total, capped at the larger of
/// `obstacle_distance_cap_m` and `min_check_distance_m`.
fn free_travel(
    p: &DwaParams,
    costs: &CostGrid,
    s: Pose2,
    cmd: VelocityCommand,
    travelled_m: f64,
) -> f64 {
    let limit = clearance_limit(p, costs.clearance_m([s.x, s.y]));
    let cap = p.obstacle_distance_cap_m.max(p.min_check_distance_m);
    let (v, w) = (cmd.linear_mps, cmd.angular_radps);
    let kappa = if v > 1e-9 { w / v } else { 0.0 };
    let ds = costs.geometry().resolution_m;
    let (mut s, mut free) = (s, travelled_m);
    while free < cap {
        s = arc_step(s, kappa, ds);
        if costs.clearance_m([s.x, s.y]) < limit {
            break;
        }
        free += ds;
    }
    free.min(cap)
}

/// Distance from `q` to segment `a b` and the parameter of the closest point.
fn segment_distance(q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((a[0] + t * dx - q[0]).hypot(a[1] + t * dy - q[1]), t)
}

fn seg_len(points: &[[f64; 2]], i: usize) -> f64 {
    (points[i + 1][0] - points[i][0]).hypot(points[i + 1][1] - points[i][1])
}

/// Closest point of segments `[first, last)` to `q`: `(distance, segment, parameter)`.
fn project(points: &[[f64; 2]], q: [f64; 2], (first, last): (usize, usize)) -> (f64, usize, f64) {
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
fn point_ahead(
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
fn track(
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
    Tracking {
        deviation_m,
        obstructed,
        goal_distance_m,
        segments: (best, last),
    }
}

/// Fraction of in-grid cells within `radius_m` of `q` that hold an obstacle.
fn obstacle_density(costs: &CostGrid, q: [f64; 2], radius_m: f64) -> f64 {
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
fn adapt(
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
    out.crowding = crowding;
    out.path_deviation_m = tracking.deviation_m;
}

impl Scoring<'_> {
    /// The objective for one admissible trajectory, and its heading target.
    fn score(&self, trajectory: &[Pose2], v: f64, free_m: f64) -> (f64, [f64; 2]) {
        let p = self.params;
        let end = trajectory[trajectory.len() - 1];
        let (d, seg, t) = project(self.points, [end.x, end.y], self.tracking.segments);
        let target = point_ahead(self.costs, self.points, seg, t, p.lookahead_m);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GridMap, InflationParams};

    fn free_costs() -> CostGrid {
        let map = GridMap::new([0.0, 0.0], 0.05, 100, 100).expect("valid grid");
        map.inflate(&InflationParams::default())
    }

    fn line() -> Path {
        Path {
            points_m: vec![[0.5, 2.5], [4.5, 2.5]],
        }
    }

    #[test]
    fn from_rest_the_command_stays_inside_the_window() {
        let (costs, path) = (free_costs(), line());
        let mut dwa = DwaPlanner::new(DwaParams::default());
        let input = DwaInput {
            pose: Pose2::new(1.0, 2.5, 0.0),
            velocity: VelocityCommand::default(),
            path: &path,
            costs: &costs,
        };
        let out = dwa.step(&mut DwaState::default(), &input);
        assert!(!out.blocked && out.admissible == 11 * 21, "{out:?}");
        assert!(
            (out.command.linear_mps - 0.05).abs() < 1e-12,
            "full step: {out:?}"
        );
        assert!(out.command.angular_radps.abs() <= 0.3 + 1e-12);
        assert_eq!(dwa.trajectory().len(), horizon_steps(&dwa.params) + 1);
        assert_eq!(dwa.trajectory()[0], input.pose);
    }

    #[test]
    fn facing_away_from_the_path_turns() {
        let (costs, path) = (free_costs(), line());
        let mut dwa = DwaPlanner::new(DwaParams::default());
        let input = DwaInput {
            pose: Pose2::new(1.0, 2.5, 2.5),
            velocity: VelocityCommand::default(),
            path: &path,
            costs: &costs,
        };
        let out = dwa.step(&mut DwaState::default(), &input);
        assert!(
            out.command.angular_radps < -0.29,
            "turns right, towards +x: {out:?}"
        );
    }

    #[test]
    fn bad_numbers_give_a_finite_stop() {
        let (costs, path) = (free_costs(), line());
        let mut dwa = DwaPlanner::new(DwaParams::default());
        let velocity = VelocityCommand {
            linear_mps: 0.3,
            angular_radps: 0.0,
        };
        let nan_pose = DwaInput {
            pose: Pose2::new(f64::NAN, 2.5, 0.0),
            velocity,
            path: &path,
            costs: &costs,
        };
        let out = dwa.step(&mut DwaState::default(), &nan_pose);
        assert!(
            out.blocked && (out.command.linear_mps - 0.25).abs() < 1e-12,
            "brakes"
        );
        let nan_velocity = DwaInput {
            pose: Pose2::new(1.0, 2.5, 0.0),
            velocity: VelocityCommand {
                linear_mps: f64::NAN,
                angular_radps: 0.0,
            },
            ..nan_pose
        };
        let out = dwa.step(&mut DwaState::default(), &nan_velocity);
        assert!(out.blocked && out.command == VelocityCommand::default());
    }

    #[test]
    fn free_travel_stops_at_a_wall_ahead() {
        let mut map = GridMap::new([0.0, 0.0], 0.05, 100, 100).expect("valid grid");
        map.set_obstacle_rect_m([3.0, 0.0], [3.5, 5.0]);
        let costs = map.inflate(&InflationParams::default());
        let p = DwaParams::default();
        let ahead = free_travel(
            &p,
            &costs,
            Pose2::new(2.0, 2.5, 0.0),
            VelocityCommand::default(),
            0.0,
        );
        // The disc stops at robot radius + margin (0.25 m) from the face at x = 3.0.
        assert!((ahead - 0.75).abs() <= 0.05 + 1e-9, "{ahead}");
        let away = free_travel(
            &p,
            &costs,
            Pose2::new(2.0, 2.5, 3.0),
            VelocityCommand::default(),
            0.0,
        );
        assert_eq!(away, p.obstacle_distance_cap_m);
    }
}
