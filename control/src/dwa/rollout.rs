//! Forward simulation of a command and its admissibility (clearance, free travel).

use crate::grid::CostGrid;
use crate::messages::{Pose2, VelocityCommand, wrap_angle};

use super::*;

/// Integration steps over the horizon.
pub(super) fn horizon_steps(p: &DwaParams) -> usize {
    ((p.horizon_secs / p.sim_step_secs - 1e-9).ceil() as usize).clamp(1, 10_000)
}

/// The `i`-th of `n` evenly spread values in `[lo, hi]` (the midpoint when `n` is 1).
pub(super) fn sample(lo: f64, hi: f64, i: usize, n: usize) -> f64 {
    if n <= 1 {
        0.5 * (lo + hi)
    } else {
        lo + (hi - lo) * i as f64 / (n - 1) as f64
    }
}

/// Decelerate both speeds towards zero at the acceleration limits.
pub(super) fn brake_command(p: &DwaParams, current: VelocityCommand) -> VelocityCommand {
    let dt = p.control_period_secs;
    let toward_zero = |x: f64, step: f64| x - x.clamp(-step, step);
    VelocityCommand {
        linear_mps: toward_zero(current.linear_mps, p.max_accel_mps2 * dt),
        angular_radps: toward_zero(current.angular_radps, p.max_angular_accel_radps2 * dt),
    }
}

/// `dx.hypot(dy) <= r`, without the libm call where the squared norm already says no:
/// `dx^2 + dy^2` is within a few ulps of the true square and `hypot` within one ulp of the
/// true norm, so past a relative margin of 1e-9 both agree (the rollouts test this some 5000
/// times a step, nearly always far from the goal).
pub(super) fn within(dx: f64, dy: f64, r: f64) -> bool {
    if r > 1e-100 && dx * dx + dy * dy > r * r * (1.0 + 1e-9) {
        return false;
    }
    dx.hypot(dy) <= r
}

/// One unicycle step of `ds` metres at curvature `kappa` (1/m), midpoint heading.
pub(super) fn arc_step(s: Pose2, kappa: f64, ds: f64) -> Pose2 {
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
pub(super) fn clearance_limit(p: &DwaParams, start: f64) -> f64 {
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
pub(super) fn simulate(
    p: &DwaParams,
    costs: &CostGrid,
    pose: Pose2,
    goal: [f64; 2],
    v: f64,
    w: f64,
    out: &mut Vec<Pose2>,
) -> Option<f64> {
    let start = costs.clearance_m([pose.x, pose.y]);
    let limit = clearance_limit(p, start);
    let steps = horizon_steps(p);
    let dt = p.sim_step_secs;
    out.clear();
    out.push(pose);
    let mut s = pose;
    // Each step moves the disc by |v| dt; a point within the last checked point's safe
    // radius (`CostGrid::clearance_safe_radius_m`) needs no check of its own.
    let step_m = (v * dt).abs();
    let (mut travelled, mut safe_m) = (
        0.0,
        costs.clearance_safe_radius_m([pose.x, pose.y], start, limit),
    );
    for _ in 0..steps {
        let mid = s.yaw + 0.5 * w * dt;
        s = Pose2::new(
            s.x + v * dt * mid.cos(),
            s.y + v * dt * mid.sin(),
            wrap_angle(s.yaw + w * dt),
        );
        travelled += step_m;
        if travelled >= safe_m {
            let c = costs.clearance_m([s.x, s.y]);
            if c < limit {
                return None;
            }
            safe_m = travelled + costs.clearance_safe_radius_m([s.x, s.y], c, limit);
        }
        out.push(s);
        if within(s.x - goal[0], s.y - goal[1], p.goal_reached_m) {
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
pub(super) fn free_travel(
    p: &DwaParams,
    costs: &CostGrid,
    s: Pose2,
    cmd: VelocityCommand,
    travelled_m: f64,
) -> f64 {
    let start = costs.clearance_m([s.x, s.y]);
    let limit = clearance_limit(p, start);
    let cap = p.obstacle_distance_cap_m.max(p.min_check_distance_m);
    let (v, w) = (cmd.linear_mps, cmd.angular_radps);
    let kappa = if v > 1e-9 { w / v } else { 0.0 };
    let ds = costs.geometry().resolution_m;
    // As in `simulate`: each step moves ds; points within the safe radius of the last
    // checked one need no check.
    let mut safe_m = costs.clearance_safe_radius_m([s.x, s.y], start, limit);
    let (mut s, mut free, mut along) = (s, travelled_m, 0.0);
    while free < cap {
        s = arc_step(s, kappa, ds);
        along += ds;
        if along >= safe_m {
            let c = costs.clearance_m([s.x, s.y]);
            if c < limit {
                break;
            }
            safe_m = along + costs.clearance_safe_radius_m([s.x, s.y], c, limit);
        }
        free += ds;
    }
    free.min(cap)
}
