//! The planner: the dynamic window, sampling, and the choice of the best admissible command.

use crate::grid::CostGrid;
use crate::messages::{Pose2, VelocityCommand};

use super::*;

/// Where the robot stands relative to the path.
pub(super) struct Tracking {
    pub(super) deviation_m: f64,
    /// The path within the scoring window crosses a cell the robot cannot enter.
    pub(super) obstructed: bool,
    pub(super) goal_distance_m: f64,
    /// Segments `[first, last)` against which trajectory ends are scored.
    pub(super) segments: (usize, usize),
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
