//! A waypoint follower for a planar robot on a known pose.
//!
//! Input: the robot's [`Pose2`] (ground truth or odometry). Output: a [`VelocityCommand`].
//!
//! The robot visits the waypoints in order, then the goal. It turns towards the active
//! target with a proportional law on the heading error, slows down while the error is large
//! (`v = v_max * max(0, cos(error))`, so it turns on the spot when facing away) and near the
//! goal, and stops inside the goal tolerance. It does not see obstacles: the route's
//! waypoints must keep it clear of them (the camera pipeline plans its own route).

use serde::{Deserialize, Serialize};

use crate::messages::{Pose2, VelocityCommand, wrap_angle};

/// Tuning of [`GoToGoal`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoToGoalParams {
    /// Cruise speed, m/s (typically 0.2-0.5 for an indoor robot).
    pub max_speed_mps: f64,
    /// Largest turn rate, rad/s.
    pub max_turn_rate_radps: f64,
    /// Proportional gain from heading error (rad) to turn rate (rad/s), 1/s.
    pub heading_gain: f64,
    /// A waypoint counts as reached within this distance, metres.
    pub waypoint_tolerance_m: f64,
    /// Distance from the goal over which the speed ramps down to zero, metres.
    pub slowdown_distance_m: f64,
}

impl Default for GoToGoalParams {
    fn default() -> Self {
        Self {
            max_speed_mps: 0.35,
            max_turn_rate_radps: 2.0,
            heading_gain: 3.0,
            waypoint_tolerance_m: 0.15,
            slowdown_distance_m: 0.3,
        }
    }
}

/// The follower's state: which target is active.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GoToGoalState {
    /// Index of the active target in `waypoints ++ [goal]`.
    pub active: usize,
}

/// A waypoint follower: the route and its tuning (the model); its state is [`GoToGoalState`].
#[derive(Clone, Debug, PartialEq)]
pub struct GoToGoal {
    /// Tuning.
    pub params: GoToGoalParams,
    /// Intermediate targets `(x, y)`, metres, visited in order.
    pub waypoints: Vec<[f64; 2]>,
    /// Final target `(x, y)`, metres.
    pub goal: [f64; 2],
    /// Within this distance of the goal the robot stops, metres.
    pub goal_tolerance_m: f64,
}

impl GoToGoal {
    /// The command for the current pose; advances `state` past reached waypoints.
    pub fn command(&self, state: &mut GoToGoalState, pose: Pose2) -> VelocityCommand {
        while state.active < self.waypoints.len() {
            let [wx, wy] = self.waypoints[state.active];
            if (wx - pose.x).hypot(wy - pose.y) > self.params.waypoint_tolerance_m {
                break;
            }
            state.active += 1;
        }
        let is_goal = state.active >= self.waypoints.len();
        let [tx, ty] = if is_goal {
            self.goal
        } else {
            self.waypoints[state.active]
        };
        let distance = (tx - pose.x).hypot(ty - pose.y);
        if is_goal && distance <= self.goal_tolerance_m {
            return VelocityCommand::default();
        }
        let error = wrap_angle((ty - pose.y).atan2(tx - pose.x) - pose.yaw);
        let p = &self.params;
        let turn = (p.heading_gain * error).clamp(-p.max_turn_rate_radps, p.max_turn_rate_radps);
        let mut speed = p.max_speed_mps * error.cos().max(0.0);
        if is_goal && p.slowdown_distance_m > 0.0 {
            speed *= (distance / p.slowdown_distance_m).clamp(0.2, 1.0);
        }
        VelocityCommand {
            linear_mps: speed,
            angular_radps: turn,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn follower() -> GoToGoal {
        GoToGoal {
            params: GoToGoalParams::default(),
            waypoints: vec![[1.0, 0.0]],
            goal: [1.0, 1.0],
            goal_tolerance_m: 0.1,
        }
    }

    #[test]
    fn facing_the_target_drives_straight() {
        let mut state = GoToGoalState::default();
        let cmd = follower().command(&mut state, Pose2::new(0.0, 0.0, 0.0));
        assert!((cmd.linear_mps - 0.35).abs() < 1e-12);
        assert!(cmd.angular_radps.abs() < 1e-12);
    }

    #[test]
    fn facing_away_turns_on_the_spot() {
        let mut state = GoToGoalState::default();
        let cmd = follower().command(&mut state, Pose2::new(0.0, 0.0, std::f64::consts::PI));
        assert_eq!(cmd.linear_mps, 0.0);
        assert!(cmd.angular_radps.abs() > 1.0);
    }

    #[test]
    fn reached_waypoint_switches_to_goal_and_goal_stops() {
        let f = follower();
        let mut state = GoToGoalState::default();
        let cmd = f.command(&mut state, Pose2::new(0.95, 0.0, 0.0));
        assert_eq!(state.active, 1);
        assert!(cmd.angular_radps > 0.0, "goal is to the left");
        let stop = f.command(&mut state, Pose2::new(1.0, 0.95, 0.0));
        assert_eq!(stop, VelocityCommand::default());
    }
}
