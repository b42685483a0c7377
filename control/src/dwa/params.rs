//! Tuning, state and the messages in and out of the planner.

use serde::{Deserialize, Serialize};

use crate::astar::Path;
use crate::grid::CostGrid;
use crate::messages::{Pose2, VelocityCommand};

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
    /// The least lookahead, metres (default 0.2). Each step the lookahead is shortened, in
    /// steps of a quarter of the difference, while the straight line from the robot to the
    /// point that far along the path crosses a cell the robot's centre cannot enter: a
    /// path that bends round an obstacle's corner aims the robot along its next stretch,
    /// not at a point past the corner it cannot drive straight to. At `lookahead_m` (or
    /// above) the lookahead is fixed.
    pub min_lookahead_m: f64,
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
    /// Turning in place towards a path that lies far off the heading.
    pub rotation: RotationParams,
    /// The adaptation rule.
    pub adaptive: AdaptiveParams,
}

impl DwaParams {
    /// The clearance beyond which the planner's choices no longer depend on its value,
    /// metres. Trajectories are only compared with clearance limits up to
    /// `robot_radius_m + safety_margin_m`, a limit that only a start clearance below
    /// `robot_radius_m + 1.5 safety_margin_m` lowers (see `clearance_limit`), and the
    /// adaptive crowding only reads clearances below `robot_radius_m + near_distance_m`
    /// (above, its nearness is negative and loses to the obstacle density, which is never
    /// negative). So a [`crate::CostGrid`] whose clearances are exact below this (see
    /// [`crate::CostGrid::with_distance_horizon`]) gives the same commands as an exact one.
    pub fn clearance_horizon_m(&self) -> f64 {
        let margin = 1.5 * self.safety_margin_m.max(0.0);
        self.robot_radius_m + margin.max(self.adaptive.near_distance_m.max(1e-6))
    }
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
            min_lookahead_m: 0.2,
            obstacle_distance_cap_m: 1.5,
            path_distance_cap_m: 0.5,
            goal_slowdown_m: 0.5,
            goal_reached_m: 0.05,
            weights: DwaWeights::default(),
            rotation: RotationParams::default(),
            adaptive: AdaptiveParams::default(),
        }
    }
}

/// The rotation shim, as nav2's `RotationShimController`: when the path ahead (the point
/// the step's lookahead along it from the robot, see [`DwaParams::min_lookahead_m`]) lies
/// more than `start_rad` off the heading, the robot brakes and turns in place towards it
/// until it lies within `stop_rad`; only then does the window search take over again. A
/// path through an obstacle is A*'s to replace: the shim would turn the robot back towards
/// it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RotationParams {
    /// Use the shim (default true).
    pub enabled: bool,
    /// Heading error that starts a turn in place, radians (default 0.8; nav2's is 0.785).
    pub start_rad: f64,
    /// Heading error that ends it, radians (default 0.3).
    pub stop_rad: f64,
    /// Turn rate in place, rad/s (default 0.8: 0.08 rad of heading per 0.1 s step, inside
    /// the papers' 0.2 rad bound on the steering-angle change).
    pub turn_rate_radps: f64,
}

impl Default for RotationParams {
    fn default() -> Self {
        Self {
            enabled: true,
            start_rad: 0.8,
            stop_rad: 0.3,
            turn_rate_radps: 0.8,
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
    /// The rotation shim is turning the robot towards the path.
    pub rotating: bool,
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
    /// The heading target's distance along the path this step, metres (see
    /// [`DwaParams::min_lookahead_m`]).
    pub lookahead_m: f64,
    /// Crowding in [0, 1] (see the module docs).
    pub crowding: f64,
    /// Distance from the robot to the path, metres.
    pub path_deviation_m: f64,
    /// The chosen trajectory's heading target on the path, world metres.
    pub target_m: [f64; 2],
    /// The rotation shim turned the robot in place instead of searching the window (see
    /// [`RotationParams`]).
    pub rotating: bool,
}
