//! The navigation stack's behaviour on 200 x 200 grids (the papers' size, 0.05 m cells):
//! A* is optimal on an empty grid, detours around walls, fails cleanly when blocked, is
//! deterministic and keeps away from obstacles when the safety cost is on; the smoother
//! never enters inscribed cells, stays short and lowers the heading changes; DWA drives a
//! simulated unicycle to the goal within its acceleration limits, around a box on its path,
//! and reports when it is boxed in; the whole chain keeps the steering-angle variation
//! under IRDC-Net's 0.05 rad bound (Binary-SegNet's is 0.2 rad).

use roboloop_control::{
    AStarParams, AStarPlanner, CostGrid, DwaInput, DwaParams, DwaPlanner, DwaState, GridMap,
    InflationParams, Path, PathSmoother, Pose2, RotationParams, SteeringMeter, VelocityCommand,
};

const RES_M: f64 = 0.05;

fn empty_map() -> GridMap {
    GridMap::new([0.0, 0.0], RES_M, 200, 200).expect("valid grid")
}

fn cost_grid(map: &GridMap) -> CostGrid {
    map.inflate(&InflationParams::default())
}

/// Smallest centre distance to an obstacle over a path's points, metres.
fn min_clearance(costs: &CostGrid, path: &Path) -> f64 {
    path.points_m
        .iter()
        .map(|&p| costs.distance_m(costs.geometry().world_to_cell(p).expect("inside")))
        .fold(f64::INFINITY, f64::min)
}

/// Distance from a point to an axis-aligned rectangle, metres.
fn rect_distance(p: [f64; 2], min: [f64; 2], max: [f64; 2]) -> f64 {
    let dx = (min[0] - p[0]).max(p[0] - max[0]).max(0.0);
    let dy = (min[1] - p[1]).max(p[1] - max[1]).max(0.0);
    dx.hypot(dy)
}

/// Two boxes between start and goal, as in Binary-SegNet Figure 13b.
fn two_box_map() -> GridMap {
    let mut map = empty_map();
    map.set_obstacle_rect_m([3.0, 2.0], [4.0, 6.5]);
    map.set_obstacle_rect_m([6.0, 4.0], [7.0, 9.0]);
    map
}

#[test]
fn astar_on_an_empty_grid_is_octile_optimal() {
    let costs = cost_grid(&empty_map());
    let (start, goal) = ([0.525, 1.025], [7.525, 4.525]);
    let path = AStarPlanner::default()
        .plan(&costs, start, goal)
        .expect("reachable");
    // 140 x 70 cells: 70 diagonal steps and 70 straight ones.
    let octile = RES_M * (140.0 + (2.0_f64.sqrt() - 1.0) * 70.0);
    assert!(
        (path.length_m() - octile).abs() < 1e-9,
        "{} vs {octile}",
        path.length_m()
    );
    let near = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-9;
    assert!(near(path.points_m[0], start) && near(path.points_m[path.points_m.len() - 1], goal));
}

#[test]
fn astar_goes_around_a_wall_and_returns_none_when_blocked() {
    let mut map = empty_map();
    map.set_obstacle_rect_m([4.9, 0.0], [5.1, 8.0]);
    let costs = cost_grid(&map);
    let mut planner = AStarPlanner::default();
    let path = planner
        .plan(&costs, [2.0, 2.0], [8.0, 2.0])
        .expect("around");
    assert!(
        path.points_m.iter().any(|p| p[1] > 8.0),
        "passes the wall's end"
    );
    for &p in &path.points_m {
        let cell = costs.geometry().world_to_cell(p).expect("inside");
        assert!(
            costs.is_traversable(cell),
            "point {p:?} in an inscribed cell"
        );
    }
    assert!(path.length_m() > 2.0 * 6.0_f64.hypot(3.0));

    map.set_obstacle_rect_m([4.9, 8.0], [5.1, 10.0]);
    let closed = cost_grid(&map);
    assert!(planner.plan(&closed, [2.0, 2.0], [8.0, 2.0]).is_none());
}

#[test]
fn astar_is_deterministic() {
    let costs = cost_grid(&two_box_map());
    let mut planner = AStarPlanner::default();
    let a = planner
        .plan(&costs, [1.0, 1.0], [9.0, 9.0])
        .expect("reachable");
    let b = planner
        .plan(&costs, [1.0, 1.0], [9.0, 9.0])
        .expect("reachable");
    let c = AStarPlanner::default()
        .plan(&costs, [1.0, 1.0], [9.0, 9.0])
        .expect("reachable");
    let bits = |p: &Path| -> Vec<[u64; 2]> {
        p.points_m
            .iter()
            .map(|q| [q[0].to_bits(), q[1].to_bits()])
            .collect()
    };
    assert_eq!(bits(&a), bits(&b), "same planner twice");
    assert_eq!(bits(&a), bits(&c), "fresh planner");
}

#[test]
fn safety_cost_pushes_the_path_away_from_obstacles() {
    let costs = cost_grid(&two_box_map());
    let plan = |safety_weight| {
        AStarPlanner::new(AStarParams { safety_weight })
            .plan(&costs, [1.0, 1.0], [9.0, 9.0])
            .expect("reachable")
    };
    let (shortest, safe) = (plan(0.0), plan(2.0));
    let (c0, c2) = (
        min_clearance(&costs, &shortest),
        min_clearance(&costs, &safe),
    );
    assert!(c2 > c0 + 0.1, "clearance {c2} with safety vs {c0} without");
    assert!(safe.length_m() >= shortest.length_m());
}

#[test]
fn smoothing_stays_clear_short_and_straighter() {
    let costs = cost_grid(&two_box_map());
    let raw = AStarPlanner::default()
        .plan(&costs, [1.0, 1.0], [9.0, 9.0])
        .expect("reachable");
    let smooth = PathSmoother::default().smooth(&costs, &raw);
    for pair in smooth.points_m.windows(2) {
        assert!(
            costs.segment_cost(pair[0], pair[1], 0.0).is_some(),
            "segment {pair:?} enters an inscribed cell"
        );
    }
    assert!(
        smooth.length_m() <= raw.length_m() * 1.03,
        "{} vs raw {}",
        smooth.length_m(),
        raw.length_m()
    );
    let (turn_raw, turn_smooth) = (
        raw.max_heading_change_rad(),
        smooth.max_heading_change_rad(),
    );
    assert!(
        turn_smooth < 0.5 * turn_raw,
        "{turn_smooth} vs raw {turn_raw}"
    );
    assert_eq!(smooth.points_m.first(), raw.points_m.first());
    assert_eq!(smooth.points_m.last(), raw.points_m.last());
}

/// The result of driving a unicycle with DWA commands.
struct Run {
    reached: bool,
    poses: Vec<Pose2>,
    commands: Vec<VelocityCommand>,
}

/// Closed loop: ideal unicycle (exact arc integration, independent of the planner's own
/// model), the command fed back as the current velocity, stop within 0.15 m of the goal.
fn drive(costs: &CostGrid, path: &Path, start: Pose2, params: DwaParams) -> Run {
    let dt = params.control_period_secs;
    let mut planner = DwaPlanner::new(params);
    let mut state = DwaState::default();
    let (mut pose, mut velocity) = (start, VelocityCommand::default());
    let goal = *path.points_m.last().expect("non-empty path");
    let mut run = Run {
        reached: false,
        poses: vec![pose],
        commands: Vec::new(),
    };
    for _ in 0..1500 {
        if (goal[0] - pose.x).hypot(goal[1] - pose.y) < 0.15 {
            run.reached = true;
            break;
        }
        let input = DwaInput {
            pose,
            velocity,
            path,
            costs,
        };
        let out = planner.step(&mut state, &input);
        assert!(!out.blocked, "blocked at {pose:?}");
        let (v, w) = (out.command.linear_mps, out.command.angular_radps);
        if w.abs() < 1e-9 {
            pose.x += v * dt * pose.yaw.cos();
            pose.y += v * dt * pose.yaw.sin();
        } else {
            let yaw = pose.yaw + w * dt;
            pose.x += v / w * (yaw.sin() - pose.yaw.sin());
            pose.y -= v / w * (yaw.cos() - pose.yaw.cos());
            pose.yaw = roboloop_control::messages::wrap_angle(yaw);
        }
        velocity = out.command;
        run.poses.push(pose);
        run.commands.push(out.command);
    }
    run
}

fn assert_within_limits(run: &Run, p: &DwaParams) {
    let dt = p.control_period_secs;
    let mut last = VelocityCommand::default();
    for c in &run.commands {
        assert!((c.linear_mps - last.linear_mps).abs() <= p.max_accel_mps2 * dt + 1e-9);
        let dw = (c.angular_radps - last.angular_radps).abs();
        assert!(dw <= p.max_angular_accel_radps2 * dt + 1e-9, "dw {dw}");
        assert!(c.linear_mps >= 0.0 && c.linear_mps <= p.max_speed_mps + 1e-12);
        assert!(c.angular_radps.abs() <= p.max_turn_rate_radps + 1e-12);
        last = *c;
    }
}

fn straight_path() -> Path {
    let mut points_m = Vec::new();
    roboloop_control::smoothing::resample_into(&[[1.0, 5.0], [9.0, 5.0]], RES_M, &mut points_m);
    Path { points_m }
}

#[test]
fn dwa_follows_a_straight_path_in_free_space() {
    let costs = cost_grid(&empty_map());
    let params = DwaParams::default();
    let run = drive(
        &costs,
        &straight_path(),
        Pose2::new(1.0, 5.0, 0.0),
        params.clone(),
    );
    assert!(run.reached, "ended at {:?}", run.poses.last());
    assert_within_limits(&run, &params);
    let worst = run
        .poses
        .iter()
        .map(|p| (p.y - 5.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.02, "strays {worst} m from a straight path");
    assert!(
        run.commands.len() < 250,
        "took {} steps for 8 m",
        run.commands.len()
    );
}

#[test]
fn dwa_avoids_boxes_on_the_path() {
    // Half sizes and lateral offsets from the path: centred, off to either side, wide.
    for (half, dy) in [
        (0.25, 0.0),
        (0.15, -0.05),
        (0.25, 0.2),
        (0.4, -0.3),
        (0.4, 0.05),
    ] {
        let (lo, hi) = ([5.0 - half, 5.0 + dy - half], [5.0 + half, 5.0 + dy + half]);
        let mut map = empty_map();
        map.set_obstacle_rect_m(lo, hi);
        let costs = cost_grid(&map);
        // The window search alone: the path runs through the box, and the rotation shim
        // would turn the robot back towards it (in the loop, A* replans around the box).
        let params = DwaParams {
            rotation: RotationParams {
                enabled: false,
                ..RotationParams::default()
            },
            ..DwaParams::default()
        };
        let run = drive(
            &costs,
            &straight_path(),
            Pose2::new(1.0, 5.0, 0.0),
            params.clone(),
        );
        assert!(
            run.reached,
            "box {lo:?}-{hi:?}: ended at {:?}",
            run.poses.last()
        );
        assert_within_limits(&run, &params);
        let clearance = run
            .poses
            .iter()
            .map(|p| rect_distance([p.x, p.y], lo, hi))
            .fold(f64::INFINITY, f64::min);
        assert!(
            clearance > params.robot_radius_m,
            "box {lo:?}-{hi:?}: came within {clearance} m"
        );
    }
}

#[test]
fn dwa_reports_blocked_when_boxed_in() {
    let mut map = empty_map();
    // A 0.8 m square room around the robot with 0.1 m walls.
    map.set_obstacle_rect_m([4.5, 4.5], [5.5, 4.6]);
    map.set_obstacle_rect_m([4.5, 5.4], [5.5, 5.5]);
    map.set_obstacle_rect_m([4.5, 4.5], [4.6, 5.5]);
    map.set_obstacle_rect_m([5.4, 4.5], [5.5, 5.5]);
    let costs = cost_grid(&map);
    let path = straight_path();
    let mut planner = DwaPlanner::new(DwaParams::default());
    let input = DwaInput {
        pose: Pose2::new(5.0, 5.0, 0.0),
        velocity: VelocityCommand::default(),
        path: &path,
        costs: &costs,
    };
    let out = planner.step(&mut DwaState::default(), &input);
    assert!(out.blocked, "{out:?}");
    assert!(out.command.linear_mps < DwaParams::default().min_progress_speed_mps);

    // The same start in open space is not blocked.
    let open = cost_grid(&empty_map());
    let free = planner.step(
        &mut DwaState::default(),
        &DwaInput {
            costs: &open,
            ..input
        },
    );
    assert!(!free.blocked && free.command.linear_mps > 0.0, "{free:?}");
}

#[test]
fn planned_smoothed_and_tracked_path_reaches_the_goal_smoothly() {
    let map = two_box_map();
    let costs = cost_grid(&map);
    let raw = AStarPlanner::default()
        .plan(&costs, [1.0, 1.0], [9.0, 9.0])
        .expect("reachable");
    let path = PathSmoother::default().smooth(&costs, &raw);
    let params = DwaParams::default();
    let run = drive(&costs, &path, Pose2::new(1.0, 1.0, 0.0), params.clone());
    assert!(run.reached, "ended at {:?}", run.poses.last());
    assert_within_limits(&run, &params);
    let mut meter = SteeringMeter::default();
    run.poses.iter().for_each(|p| meter.push_heading(p.yaw));
    let stats = meter.stats();
    eprintln!("closed-loop steering: {stats:?}");
    // Binary-SegNet bounds the variation by 0.2 rad, IRDC-Net by 0.05 rad; at 10 Hz the
    // turn-rate limit alone allows 0.15 rad, so the stricter bound tests the planners.
    assert!(stats.variation_rad() < 0.05, "IRDC-Net bound: {stats:?}");
    for p in &run.poses {
        assert!(costs.clearance_m([p.x, p.y]) > params.robot_radius_m);
    }
}
