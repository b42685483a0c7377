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
//!   lies a lookahead along the path past the end point's projection on the path
//!   (`lookahead_m`, shortened towards `min_lookahead_m` while the line from the robot to
//!   the point that far along the path is not clear), moved further on while it falls in
//!   an inscribed cell (a path through a new obstacle aims the robot past it);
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
//!
//! Why the lookahead is cut to what the robot can see: with a fixed 0.6 m lookahead, where
//! the path bends round an obstacle's corner the target lies past the corner, where the
//! robot cannot drive straight; the window search turned it towards open floor and the
//! rotation shim turned it back, for tens of seconds. Cutting it towards `min_lookahead_m`
//! (0.2 m) while the line to it is not clear took `mr_scenario2` (seeds 0..50) from 48 and
//! 47 of 50 to 50 and 50 with the real-valued twin and the IRDC-like baseline (measured
//! 2026-12-15; docs/logs/2026-12-navigation-tuning.md).

mod params;
mod planner;
mod rollout;
mod scoring;
#[cfg(test)]
mod tests;

pub use params::*;
pub use planner::*;
use rollout::*;
pub(crate) use scoring::project;
use scoring::*;
