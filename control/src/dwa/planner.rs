//! The planner: the dynamic window, sampling, and the choice of the best admissible command.

use crate::grid::CostGrid;
use crate::messages::{Pose2, VelocityCommand, wrap_angle};

use super::*;

/// Where the robot stands relative to the path.
pub(super) struct Tracking {
    pub(super) deviation_m: f64,
    /// The path within the scoring window crosses a cell the robot cannot enter.
    pub(super) obstructed: bool,
    pub(super) goal_distance_m: f64,
    /// Segments `[first, last)` against which trajectory ends are scored.
    pub(super) segments: (usize, usize),
    /// The heading target's distance along the path this step.
    pub(super) lookahead_m: f64,
}

/// What scoring a trajectory needs besides the trajectory.
pub(super) struct Scoring<'a> {
    pub(super) params: &'a DwaParams,
    pub(super) weights: DwaWeights,
    pub(super) tracking: Tracking,
    pub(super) points: &'a [[f64; 2]],
    pub(super) costs: &'a CostGrid,
}

/// The planner: tuning plus two trajectory buffers.
#[derive(Clone, Debug)]
pub struct DwaPlanner {
    /// Tuning.
    pub params: DwaParams,
    pub(super) candidate: Vec<Pose2>,
    pub(super) best: Vec<Pose2>,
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
        if let Some(command) = rotate_to_path(p, state, pose, input, &scoring, v, w) {
            out.command = command;
            out.blocked = false;
            out.rotating = true;
            return out;
        }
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

/// The rotation shim (nav2's `RotationShimController`): while the path ahead lies more than
/// [`RotationParams::start_rad`] off the robot's heading, brake and turn in place towards it
/// (as fast as [`RotationParams::turn_rate_radps`] and the acceleration limits allow) until
/// it lies within [`RotationParams::stop_rad`]; `None` hands over to the window search.
///
/// Why: the window search scores free travel, so a robot that faces open floor with the
/// path behind it or off to the side (after a replan, when a wall it had not seen closes the
/// way it was taking) keeps turning towards the open floor, at the crawl its crowding
/// allows, rather than through the narrower way the path takes. A disc turns in place
/// without sweeping anything new, so the turn needs no check.
fn rotate_to_path(
    p: &DwaParams,
    state: &mut DwaState,
    pose: Pose2,
    input: &DwaInput,
    scoring: &Scoring,
    v: f64,
    w: f64,
) -> Option<VelocityCommand> {
    let r = &p.rotation;
    if !r.enabled {
        state.rotating = false;
        return None;
    }
    let points = &input.path.points_m[..];
    let (_, seg, t) = project(points, [pose.x, pose.y], scoring.tracking.segments);
    let target = point_ahead(input.costs, points, seg, t, scoring.tracking.lookahead_m);
    let (tx, ty) = (target[0] - pose.x, target[1] - pose.y);
    // At the goal there is nothing to face.
    if tx.hypot(ty) < p.goal_reached_m.max(1e-6) {
        state.rotating = false;
        return None;
    }
    let error = wrap_angle(ty.atan2(tx) - pose.yaw);
    let limit = if state.rotating {
        r.stop_rad
    } else {
        r.start_rad
    };
    state.rotating = error.abs() > limit;
    if !state.rotating {
        return None;
    }
    let dt = p.control_period_secs;
    let linear = (v - p.max_accel_mps2 * dt).max(0.0);
    // Turn towards the path, slowing so as to stop at it.
    let rate = r
        .turn_rate_radps
        .min(p.max_turn_rate_radps)
        .min((2.0 * p.max_angular_accel_radps2 * error.abs()).sqrt());
    let desired = rate.copysign(error);
    let step = p.max_angular_accel_radps2 * dt;
    let angular = desired.clamp(w - step, w + step);
    Some(VelocityCommand {
        linear_mps: linear,
        angular_radps: angular,
    })
}
