//! Unit tests of the DWA planner.

use super::*;
use crate::astar::Path;
use crate::grid::CostGrid;
use crate::grid::{GridMap, InflationParams};
use crate::messages::{Pose2, VelocityCommand};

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
