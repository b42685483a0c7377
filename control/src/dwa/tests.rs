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

#[test]
fn a_cost_grid_with_the_clearance_horizon_gives_the_same_commands() {
    // Random obstacle fields; from random poses and speeds, DWA on a cost grid whose
    // distances stop at `clearance_horizon_m` (plus two cells) must command exactly what
    // it commands on the exact grid.
    let params = DwaParams {
        robot_radius_m: 0.19,
        safety_margin_m: 0.02,
        ..DwaParams::default()
    };
    let mut state = 0x2545_f491_u32;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        f64::from(state) / f64::from(u32::MAX)
    };
    let path = line();
    let (mut exact_dwa, mut windowed_dwa) = (
        DwaPlanner::new(params.clone()),
        DwaPlanner::new(params.clone()),
    );
    let mut blocked = 0;
    for _ in 0..8 {
        let mut map = GridMap::new([0.0, 0.0], 0.05, 100, 100).expect("valid grid");
        for _ in 0..6 {
            let (x, y) = (0.5 + 4.0 * next(), 1.5 + 2.0 * next());
            let r = 0.05 + 0.2 * next();
            map.set_obstacle_rect_m([x - r, y - r], [x + r, y + r]);
        }
        // A narrow band, so the distance horizon, not the inflation radius, decides
        // which distances the windowed grid keeps.
        let inflation = InflationParams {
            robot_radius_m: 0.19,
            inflation_radius_m: 0.3,
            cost_scaling_per_m: 5.0,
        };
        let exact = map.inflate(&inflation);
        let horizon = params.clearance_horizon_m() + 2.0 * 0.05;
        let mut windowed = CostGrid::with_distance_horizon(*map.geometry(), horizon);
        windowed.update(&map, &inflation);
        for _ in 0..40 {
            let pose = Pose2::new(0.5 + 4.0 * next(), 2.0 + next(), 6.0 * next() - 3.0);
            let velocity = VelocityCommand {
                linear_mps: 0.3 * next(),
                angular_radps: next() - 0.5,
            };
            let input = |costs| DwaInput {
                pose,
                velocity,
                path: &path,
                costs,
            };
            let a = exact_dwa.step(&mut DwaState::default(), &input(&exact));
            let b = windowed_dwa.step(&mut DwaState::default(), &input(&windowed));
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "at {pose:?}");
            blocked += usize::from(a.blocked);
        }
    }
    assert!(
        blocked < 300,
        "most samples must find a way: {blocked} blocked"
    );
}

#[test]
fn the_rotation_shim_turns_in_place_towards_a_path_far_off_the_heading() {
    // Driving north at 0.2 m/s with the path running east: the shim brakes and turns right
    // in place; the window search would keep driving (it only bends the arc).
    let (costs, path) = (free_costs(), line());
    let input = |yaw: f64, v: f64, w: f64| DwaInput {
        pose: Pose2::new(1.0, 2.5, yaw),
        velocity: VelocityCommand {
            linear_mps: v,
            angular_radps: w,
        },
        path: &path,
        costs: &costs,
    };
    let params = DwaParams::default();
    let mut dwa = DwaPlanner::new(params.clone());
    let mut state = DwaState::default();
    let out = dwa.step(&mut state, &input(std::f64::consts::FRAC_PI_2, 0.2, 0.0));
    assert!(out.rotating && state.rotating, "{out:?}");
    let braked = 0.2 - params.max_accel_mps2 * params.control_period_secs;
    assert!((out.command.linear_mps - braked).abs() < 1e-12, "{out:?}");
    let step = params.max_angular_accel_radps2 * params.control_period_secs;
    assert!((out.command.angular_radps + step).abs() < 1e-12, "{out:?}");
    // Hysteresis: 0.5 rad off keeps a turn going but does not start one.
    let out = dwa.step(&mut state, &input(0.5, 0.0, -0.8));
    assert!(out.rotating && out.command.linear_mps == 0.0, "{out:?}");
    assert!((out.command.angular_radps + 0.8).abs() < 1e-12, "{out:?}");
    let out = dwa.step(&mut DwaState::default(), &input(0.5, 0.0, 0.0));
    assert!(!out.rotating, "{out:?}");
    // Within the stop angle the window search takes over again.
    let out = dwa.step(&mut state, &input(0.2, 0.0, -0.8));
    assert!(!out.rotating && !state.rotating, "{out:?}");
    // Closed loop from driving north: the shim turns to face the path having moved a few
    // centimetres; the window search drives a wide arc instead.
    let drive = |params: DwaParams| {
        let mut dwa = DwaPlanner::new(params);
        let mut state = DwaState::default();
        let (mut pose, mut v) = (Pose2::new(1.0, 2.5, std::f64::consts::FRAC_PI_2), 0.2);
        let (mut w, mut travelled) = (0.0, 0.0);
        for _ in 0..50 {
            if pose.yaw.abs() < 0.3 {
                break;
            }
            let out = dwa.step(
                &mut state,
                &DwaInput {
                    pose,
                    velocity: VelocityCommand {
                        linear_mps: v,
                        angular_radps: w,
                    },
                    path: &path,
                    costs: &costs,
                },
            );
            (v, w) = (out.command.linear_mps, out.command.angular_radps);
            let dt = 0.1;
            pose = Pose2::new(
                pose.x + v * dt * pose.yaw.cos(),
                pose.y + v * dt * pose.yaw.sin(),
                pose.yaw + w * dt,
            );
            travelled += v * dt;
        }
        (pose.yaw.abs() < 0.3, travelled)
    };
    let (faced, shim) = drive(params.clone());
    let (plain_faced, plain) = drive(DwaParams {
        rotation: RotationParams {
            enabled: false,
            ..RotationParams::default()
        },
        ..params
    });
    assert!(faced && plain_faced, "both turn eventually");
    assert!(
        shim < 0.1 && plain > 2.0 * shim,
        "shim {shim} m, window search {plain} m"
    );
}

#[test]
fn within_agrees_with_hypot_everywhere() {
    use super::rollout::within;
    let radii = [
        0.0,
        1e-12,
        0.05,
        0.12,
        0.3,
        1.0,
        1e200,
        f64::INFINITY,
        -0.1,
        f64::NAN,
    ];
    for &r in &radii {
        let mut cases = Vec::new();
        for i in -60..=60 {
            for j in -60..=60 {
                let (dx, dy) = (f64::from(i) * 0.0031, f64::from(j) * 0.0027);
                cases.push((dx, dy));
            }
        }
        // Right at the circle, one ulp either side, and the awkward values.
        for k in 0..720 {
            let a = f64::from(k) * std::f64::consts::TAU / 720.0;
            let (dx, dy) = (r * a.cos(), r * a.sin());
            cases.extend([
                (dx, dy),
                (dx.next_up(), dy),
                (dx.next_down(), dy.next_down()),
            ]);
        }
        cases.extend([
            (f64::NAN, 0.0),
            (f64::INFINITY, 0.0),
            (1e200, 1e200),
            (1e-200, 1e-200),
            (-0.0, 0.0),
        ]);
        for (dx, dy) in cases {
            assert_eq!(
                within(dx, dy, r),
                dx.hypot(dy) <= r,
                "({dx:e}, {dy:e}) r {r:e}"
            );
        }
    }
}

#[test]
fn the_lookahead_shortens_until_the_robot_can_see_its_target() {
    // A path east, then south round a corner; a block inside the bend whose inflation
    // crosses the straight line from the robot to the point 2 m along the path, but not
    // the path.
    let path = Path {
        points_m: vec![[1.0, 2.0], [2.5, 2.0], [2.5, 0.5]],
    };
    let params = DwaParams {
        lookahead_m: 2.0,
        min_lookahead_m: 0.5,
        ..DwaParams::default()
    };
    let step = |costs: &CostGrid, params: &DwaParams| {
        let mut dwa = DwaPlanner::new(params.clone());
        let input = DwaInput {
            pose: Pose2::new(1.0, 2.0, 0.0),
            velocity: VelocityCommand::default(),
            path: &path,
            costs,
        };
        dwa.step(&mut DwaState::default(), &input)
    };
    assert_eq!(
        step(&free_costs(), &params).lookahead_m,
        2.0,
        "clear: the full lookahead"
    );
    let mut map = GridMap::new([0.0, 0.0], 0.05, 100, 100).expect("valid grid");
    map.set_obstacle_rect_m([1.9, 1.3], [2.1, 1.5]);
    let costs = map.inflate(&InflationParams::default());
    let on_path = |q: [f64; 2]| {
        let cell = costs.geometry().world_to_cell(q).expect("inside");
        costs.is_traversable(cell)
    };
    assert!(
        (0..=60).all(|i| on_path([1.0 + 0.025 * i as f64, 2.0])),
        "the first leg is clear"
    );
    assert!(!on_path([2.0, 1.66]), "the chord to the 2 m point is not");
    // One quarter step back (1.625 m: the point (2.5, 1.875)) the line is clear.
    let out = step(&costs, &params);
    assert!((out.lookahead_m - 1.625).abs() < 1e-9, "{out:?}");
    // min_lookahead_m at lookahead_m keeps it fixed.
    let fixed = DwaParams {
        min_lookahead_m: 2.0,
        ..params.clone()
    };
    assert_eq!(step(&costs, &fixed).lookahead_m, 2.0);
}
